// Shared by the runtime-vs-PyTorch parity tests (test_parity_*.cc): fixture loading, kernel
// variants and tensor comparison.
#pragma once

#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/format/loader.h"
#include "core/format/npy.h"
#include "core/graph/attributes.h"
#include "kernels/isa.h"
#include "mopt/error.h"
#include "mopt/model.h"
#include "mopt/session.h"

namespace mopt::test {

// A fixtures directory: manifest.json plus one <name>.npy per tensor.
class Fixtures {
 public:
  explicit Fixtures(const std::string& dir) : dir_(dir) {
    std::ifstream f(dir + "/manifest.json");
    if (!f)
      throw Error(dir +
                  "/manifest.json: cannot open (generate it with python3 -m mopt_export.fixtures)");
    manifest_ = nlohmann::json::parse(f);
  }
  const format::NpyArray& array(const std::string& name) {
    auto it = cache_.find(name);
    if (it == cache_.end())
      it = cache_.emplace(name, format::read_npy(dir_ + "/" + name + ".npy")).first;
    return it->second;
  }
  std::vector<float> f32(const std::string& name) { return array(name).as_f32(); }
  std::vector<int32_t> i32(const std::string& name) { return array(name).as_i32(); }
  std::vector<int64_t> shape(const std::string& name) { return array(name).shape; }
  const nlohmann::json& manifest() const { return manifest_; }

 private:
  std::string dir_;
  nlohmann::json manifest_;
  std::map<std::string, format::NpyArray> cache_;
};

struct Variant {
  std::string label;
  LoadOptions options;
};

// Passes on and off with the best ISA, every ISA of this CPU with the passes on, and (optionally)
// the reference kernels.
inline std::vector<Variant> all_variants(bool with_reference) {
  std::vector<Variant> v;
  v.push_back({"optimized", {true, false, ""}});
  v.push_back({"unoptimized", {false, false, ""}});
  for (kernels::Isa isa : kernels::supported_isas()) {
    std::string name = kernels::isa_name(isa);
    v.push_back({"optimized isa=" + name, {true, false, name}});
  }
  if (with_reference) {
    v.push_back({"reference kernels", {true, true, ""}});
    v.push_back({"reference kernels, unoptimized", {false, true, ""}});
  }
  return v;
}

inline std::vector<std::string> dense_names() {
  std::vector<std::string> n = {"backbone.stem"};
  for (int i = 0; i < 7; ++i) n.push_back("backbone.stage" + std::to_string(i));
  for (const char* s :
       {"backbone.head", "fpn.p4", "fpn.p8", "fpn.p16", "fpn.p32", "semantic_logits"})
    n.push_back(s);
  return n;
}

inline void run_on_image(Session& session, Fixtures& fx) {
  auto img = fx.f32("image");
  session.set_input("image", img.data(), img.size());
  session.run();
}

// Loads `graph` with each of all_variants(with_reference), runs it on the fixtures' image and
// calls check(session, variant label).
template <typename Check>
void run_every_variant(const std::string& graph, Fixtures& fx, bool with_reference, Check check) {
  for (const auto& variant : all_variants(with_reference)) {
    INFO("variant " << variant.label);
    auto model = Model::load(graph, variant.options);
    Session session(model);
    run_on_image(session, fx);
    check(session, variant.label);
  }
}

// Runs `python3 -m mopt_export.fixtures ARGS --out <build>/NAME` (after `before`, a command of its
// own if given) with the exporter of this tree; returns the folder. A few seconds for tiny models.
inline std::string generate_fixtures(const std::string& name, const std::string& args,
                                     const std::string& before = "") {
  const std::string dir = std::string(MOPT_BINARY_DIR) + "/" + name;
  const std::string env = "PYTHONPATH='" + std::string(MOPT_SOURCE_DIR) +
                          "/exporter' MOPT_FB_PYTHON='" + std::string(MOPT_BINARY_DIR) +
                          "/generated/python' ";
  std::string cmd = "mkdir -p '" + dir + "' && ";
  if (!before.empty()) cmd += env + before + " && ";
  cmd += env + "/usr/bin/python3 -m mopt_export.fixtures " + args + " --out '" + dir + "' > '" +
         dir + ".log' 2>&1";
  INFO("command: " << cmd);
  REQUIRE(std::system(cmd.c_str()) == 0);
  return dir;
}

struct Diff {
  bool shape_ok = false;
  double max_abs_diff = 0;
  double max_abs_ref = 0;
};

// With MOPT_PARITY_VERBOSE set, every comparison prints its numbers (for reports).
inline void report(const std::string& variant, const std::string& name, double diff, double ref) {
  if (std::getenv("MOPT_PARITY_VERBOSE"))
    std::printf("parity %-32s %-18s max|diff| %.3g  max|torch| %.3g  ratio %.3g\n", variant.c_str(),
                name.c_str(), diff, ref, ref > 0 ? diff / ref : diff);
}

inline Diff compare(const TensorView& got, const std::vector<float>& want) {
  Diff d;
  d.shape_ok = got.dtype == DType::F32 && got.num_elements() == static_cast<int64_t>(want.size());
  for (float w : want) d.max_abs_ref = std::max(d.max_abs_ref, static_cast<double>(std::fabs(w)));
  if (!d.shape_ok) {
    d.max_abs_diff = INFINITY;
    return d;
  }
  const float* g = got.f32();
  for (size_t i = 0; i < want.size(); ++i) {
    double e = std::fabs(static_cast<double>(g[i]) - want[i]);
    if (!(e <= d.max_abs_diff)) d.max_abs_diff = std::isnan(e) ? INFINITY : e;
  }
  return d;
}

// Fraction of pixels whose argmax over the last axis agrees.
inline double argmax_agreement(const TensorView& got, const std::vector<float>& want) {
  if (got.shape.empty() || got.num_elements() != static_cast<int64_t>(want.size())) return 0;
  const int64_t c = got.shape.back();
  const int64_t n = got.num_elements() / c;
  const float* g = got.f32();
  int64_t same = 0;
  for (int64_t p = 0; p < n; ++p) {
    const float* a = g + p * c;
    const float* b = want.data() + p * c;
    same += (std::max_element(a, a + c) - a) == (std::max_element(b, b + c) - b);
  }
  return n ? static_cast<double>(same) / n : 0;
}

// The dense outputs of the last run against the fixtures: each within 1e-4 of the tensor's max
// |torch|, and the semantic argmax agreeing on 99.99 % of the pixels.
inline void check_dense_outputs(const Session& session, Fixtures& fx, const std::string& variant) {
  for (const auto& name : dense_names()) {
    INFO("tensor " << name);
    auto d = compare(session.output(name), fx.f32(name));
    report(variant, name, d.max_abs_diff, d.max_abs_ref);
    CHECK(d.shape_ok);
    CHECK(d.max_abs_diff <= 1e-4 * d.max_abs_ref);
  }
  CHECK(argmax_agreement(session.output("semantic_logits"), fx.f32("semantic_logits")) >= 0.9999);
}

// The issue-4 bounds for the instance and tracking heads.
struct InstanceTolerance {
  double box_px = 1e-3;    // proposals and detection boxes, absolute pixels
  double score = 1e-5;     // proposal and detection scores, absolute
  double relative = 1e-4;  // mask logits and embeddings: max|diff| <= relative * max|torch|
};

// Pairs each PyTorch row i (score, 4 box values, optional class) with a runtime row. Rows are
// sorted by score and the sort order of equal scores is unspecified (torch.topk/sort are not
// stable), so row i may pair with another runtime row j whose score is within `score_tol`, class
// equal, box nearest. Returns got-row per want-row (-1: none); `swapped` counts pairs with j != i.
inline std::vector<int64_t> match_rows(const float* got_s, const float* got_b, const int32_t* got_c,
                                       int64_t n_got, const std::vector<float>& want_s,
                                       const std::vector<float>& want_b, const int32_t* want_c,
                                       double score_tol, double box_tol, int* swapped) {
  const int64_t n = static_cast<int64_t>(want_s.size());
  std::vector<int64_t> perm(n, -1);
  std::vector<bool> used(n_got, false);
  auto box_diff = [&](int64_t i, int64_t j) {
    double e = 0;
    for (int k = 0; k < 4; ++k)
      e = std::max(e, std::fabs(static_cast<double>(got_b[j * 4 + k]) - want_b[i * 4 + k]));
    return e;
  };
  auto fits = [&](int64_t i, int64_t j) {
    return std::fabs(static_cast<double>(got_s[j]) - want_s[i]) <= score_tol &&
           (!want_c || got_c[j] == want_c[i]);
  };
  *swapped = 0;
  for (int64_t i = 0; i < n; ++i) {
    if (i < n_got && !used[i] && fits(i, i) && box_diff(i, i) <= box_tol) {
      perm[i] = i;
    } else {
      double best = INFINITY;
      for (int64_t j = 0; j < n_got; ++j)
        if (!used[j] && fits(i, j) && box_diff(i, j) < best) best = box_diff(i, j), perm[i] = j;
      if (perm[i] < 0) continue;
      *swapped += perm[i] != i;
    }
    used[perm[i]] = true;
  }
  return perm;
}

// Max |got row perm[i] - want row i| over rows of `row` floats; INFINITY if a row is unmatched.
inline Diff compare_rows(const TensorView& got, const std::vector<float>& want,
                         const std::vector<int64_t>& perm, int64_t row) {
  Diff d;
  d.shape_ok = got.dtype == DType::F32 && got.num_elements() == static_cast<int64_t>(want.size()) &&
               static_cast<int64_t>(perm.size()) * row == static_cast<int64_t>(want.size());
  for (float w : want) d.max_abs_ref = std::max(d.max_abs_ref, static_cast<double>(std::fabs(w)));
  if (!d.shape_ok) {
    d.max_abs_diff = INFINITY;
    return d;
  }
  const float* g = got.f32();
  for (size_t i = 0; i < perm.size(); ++i) {
    if (perm[i] < 0) {
      d.max_abs_diff = INFINITY;
      continue;
    }
    for (int64_t k = 0; k < row; ++k) {
      double e = std::fabs(static_cast<double>(g[perm[i] * row + k]) - want[i * row + k]);
      if (!(e <= d.max_abs_diff)) d.max_abs_diff = std::isnan(e) ? INFINITY : e;
    }
  }
  return d;
}

// Adjacent rows of a score-sorted torch tensor whose scores are within `tol` (where the order is
// arbitrary).
inline int near_equal_pairs(const std::vector<float>& scores, double tol) {
  int n = 0;
  for (size_t i = 1; i < scores.size(); ++i)
    n += std::fabs(static_cast<double>(scores[i]) - scores[i - 1]) <= tol;
  return n;
}

struct InstanceReport {
  int proposals_swapped = 0;   // proposal rows paired with another row (near-equal torch score)
  int detections_swapped = 0;  // same for detections
};

// Proposals and detections (exact counts, the same set: every torch row paired with a runtime
// row of equal class, boxes and scores within the bounds; equal-score rows in either order), mask
// logits and embeddings (exact shapes, relative bound, rows paired as the detections) of a run
// against fixtures `fx`. `label` names the variant for MOPT_PARITY_VERBOSE.
inline InstanceReport check_instance_outputs(const Session& session, Fixtures& fx,
                                             const std::string& label,
                                             const InstanceTolerance& tol = {}) {
  InstanceReport rep;
  auto check = [&](const char* name, const Diff& d, double bound) {
    INFO("tensor " << name);
    report(label, name, d.max_abs_diff, d.max_abs_ref);
    CHECK(d.shape_ok);
    CHECK(d.max_abs_diff <= bound);
  };
  for (const char* name : {"rpn.proposals", "rpn.scores", "det_boxes", "det_scores", "det_classes",
                           "mask_logits", "embeddings"}) {
    INFO("tensor " << name);
    // Exact shapes: the variable dimension (count) must equal PyTorch's.
    CHECK(session.output(name).shape == fx.shape(name));
  }
  {
    auto boxes = session.output("rpn.proposals");
    auto scores = session.output("rpn.scores");
    auto want_b = fx.f32("rpn.proposals");
    auto want_s = fx.f32("rpn.scores");
    REQUIRE(scores.num_elements() * 4 == boxes.num_elements());
    auto perm = match_rows(scores.f32(), boxes.f32(), nullptr, scores.num_elements(), want_s,
                           want_b, nullptr, tol.score, tol.box_px, &rep.proposals_swapped);
    check("rpn.proposals", compare_rows(boxes, want_b, perm, 4), tol.box_px);
    check("rpn.scores", compare_rows(scores, want_s, perm, 1), tol.score);
  }
  auto boxes = session.output("det_boxes");
  auto scores = session.output("det_scores");
  auto cls = session.output("det_classes");
  auto want_b = fx.f32("det_boxes");
  auto want_s = fx.f32("det_scores");
  auto want_c = fx.i32("det_classes");
  REQUIRE(cls.dtype == DType::I32);
  REQUIRE(cls.num_elements() == static_cast<int64_t>(want_c.size()));
  REQUIRE(scores.num_elements() == cls.num_elements());
  REQUIRE(boxes.num_elements() == 4 * cls.num_elements());
  // Classes take part in the pairing: a row with another class stays unmatched and fails below.
  auto perm = match_rows(scores.f32(), boxes.f32(), cls.i32(), cls.num_elements(), want_s, want_b,
                         want_c.data(), tol.score, tol.box_px, &rep.detections_swapped);
  int unmatched = 0;
  for (int64_t j : perm) unmatched += j < 0;
  CHECK(unmatched == 0);
  check("det_boxes", compare_rows(boxes, want_b, perm, 4), tol.box_px);
  check("det_scores", compare_rows(scores, want_s, perm, 1), tol.score);
  const int64_t d = static_cast<int64_t>(want_c.size());
  for (const char* name : {"mask_logits", "embeddings"}) {
    auto got = session.output(name);
    auto want = fx.f32(name);
    const int64_t row = d ? static_cast<int64_t>(want.size()) / d : 0;
    auto diff = compare_rows(got, want, perm, row);
    check(name, diff, tol.relative * diff.max_abs_ref);
  }
  if (std::getenv("MOPT_PARITY_VERBOSE"))
    std::printf(
        "parity %-32s rows of near-equal score in another order than torch: %d proposals, %d "
        "detections\n",
        label.c_str(), rep.proposals_swapped, rep.detections_swapped);
  return rep;
}

// Loads the graph at `path` with its single DetectionOutput node's score_threshold set to
// `threshold` (the attribute the exporter's --score-thresh writes; everything else unchanged).
// `previous` gets the old value.
inline std::shared_ptr<const Model> load_with_score_threshold(const std::string& path,
                                                              float threshold,
                                                              const LoadOptions& options,
                                                              float* previous = nullptr) {
  auto file = format::MappedFile::open(path);
  Graph g = format::read_graph(file->data(), file->size(), path);
  int found = 0;
  for (Node& n : g.nodes) {
    if (auto* a = std::get_if<DetectionOutputAttrs>(&n.attrs)) {
      if (previous) *previous = a->score_threshold;
      a->score_threshold = threshold;
      ++found;
    }
  }
  if (found != 1)
    throw Error(path + ": expected one DetectionOutput node, found " + std::to_string(found));
  auto bytes = format::write_graph(g);
  return Model::load_from_memory(bytes.data(), bytes.size(), path + " (score_threshold changed)",
                                 options);
}

// Dense outputs and the instance and tracking heads, for fixtures that may hold equal scores: a
// swap of two proposals or detections is allowed only between scores within 1e-5 of each other.
inline void check_all_outputs(const Session& session, Fixtures& fx, const std::string& label) {
  check_dense_outputs(session, fx, label);
  auto rep = check_instance_outputs(session, fx, label);
  CHECK(rep.proposals_swapped <= 2 * near_equal_pairs(fx.f32("rpn.scores"), 1e-5));
  CHECK(rep.detections_swapped <= 2 * near_equal_pairs(fx.f32("det_scores"), 1e-5));
}

}  // namespace mopt::test
