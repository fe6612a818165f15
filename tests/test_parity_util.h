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

#include "format/loader.h"
#include "format/npy.h"
#include "graph/attributes.h"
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

// The issue-4 bounds for the instance and tracking heads.
struct InstanceTolerance {
  double box_px = 1e-3;    // proposals and detection boxes, absolute pixels
  double score = 1e-5;     // proposal and detection scores, absolute
  double relative = 1e-4;  // mask logits and embeddings: max|diff| <= relative * max|torch|
};

// Proposals, detections (same count, same classes in the same order, boxes/scores within the
// bounds), mask logits and embeddings (exact shapes, relative bound) of a run against fixtures
// `fx`. `label` names the variant.
inline void check_instance_outputs(const Session& session, Fixtures& fx, const std::string& label,
                                   const InstanceTolerance& tol = {}) {
  struct Item {
    const char* name;
    double bound;  // absolute; < 0: relative to max|torch|
  };
  const Item items[] = {{"rpn.proposals", tol.box_px},  {"rpn.scores", tol.score},
                        {"det_boxes", tol.box_px},      {"det_scores", tol.score},
                        {"mask_logits", -tol.relative}, {"embeddings", -tol.relative}};
  for (const Item& it : items) {
    INFO("tensor " << it.name);
    auto got = session.output(it.name);
    // Exact shapes: the variable dimension (count) must equal PyTorch's.
    CHECK(got.shape == fx.shape(it.name));
    auto d = compare(got, fx.f32(it.name));
    report(label, it.name, d.max_abs_diff, d.max_abs_ref);
    CHECK(d.shape_ok);
    const double bound = it.bound >= 0 ? it.bound : -it.bound * d.max_abs_ref;
    CHECK(d.max_abs_diff <= bound);
  }
  auto cls = session.output("det_classes");
  auto want = fx.i32("det_classes");
  CHECK(cls.dtype == DType::I32);
  REQUIRE(cls.num_elements() == static_cast<int64_t>(want.size()));
  int mismatched = 0;
  for (size_t i = 0; i < want.size(); ++i) mismatched += cls.i32()[i] != want[i];
  CHECK(mismatched == 0);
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

}  // namespace mopt::test
