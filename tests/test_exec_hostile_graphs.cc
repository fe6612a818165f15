// Graphs that a loader once accepted but that crashed or hung a run (issue 20), and non-finite data
// through the box ops: each is now a clear error at load or a documented safe result at run
// (graphs/README.md "Limits and non-finite data").
#include <catch2/catch.hpp>
#include <chrono>
#include <cmath>
#include <fstream>
#include <functional>
#include <iterator>
#include <limits>
#include <opencv2/core.hpp>
#include <random>

#include "core/format/loader.h"
#include "graph_builder.h"
#include "kernels/isa.h"
#include "kernels/reference/multi_level_roi_align.h"
#include "mopt/error.h"
#include "mopt/model.h"
#include "mopt/pipeline.h"
#include "mopt/session.h"
#include "op_test_util.h"

using namespace mopt;

namespace {

const std::string kTiny = std::string(MOPT_SOURCE_DIR) + "/tests/fixtures/tiny/graph.mopt";
constexpr float kHuge = 3.4e38f;
const float kNaN = std::numeric_limits<float>::quiet_NaN();
const float kInf = std::numeric_limits<float>::infinity();

std::vector<uint8_t> file_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// The tiny fixture as an editable Graph: `bytes` holds the constants it points into.
struct TinyGraph {
  std::vector<uint8_t> bytes = file_bytes(kTiny);
  Graph graph = format::read_graph(bytes.data(), bytes.size(), "tiny.mopt");

  Node& node_of(OpType op) {
    for (auto& n : graph.nodes)
      if (n.op == op) return n;
    FAIL("no node of that op");
    return graph.nodes[0];
  }
  std::vector<uint8_t> edited() const { return format::write_graph(graph); }
};

std::string load_error(const std::vector<uint8_t>& bytes,
                       const std::string& name = "hostile.mopt") {
  try {
    Model::load_from_memory(bytes.data(), bytes.size(), name);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

std::vector<std::string> isas() {
  std::vector<std::string> out{"scalar"};
  const auto best = kernels::default_isa();
  if (static_cast<int>(best) >= static_cast<int>(kernels::Isa::Avx2)) out.push_back("avx2");
  if (best == kernels::Isa::Avx512) out.push_back("avx512");
  return out;
}

// Every finite coordinate of a detection-sized output of `count` boxes.
bool boxes_finite(const TensorView& boxes) {
  const int64_t n = boxes.num_elements();
  for (int64_t i = 0; i < n; ++i)
    if (!std::isfinite(boxes.f32()[i])) return false;
  return true;
}

}  // namespace

TEST_CASE("AnchorProposals.anchor_sizes = 3.4e38 is refused at load, naming node and attribute") {
  TinyGraph t;
  auto& a = std::get<AnchorProposalsAttrs>(t.node_of(OpType::AnchorProposals).attrs);
  a.anchor_sizes.assign(a.anchor_sizes.size(), kHuge);
  const std::string msg = load_error(t.edited());
  CHECK_THAT(msg, Catch::Contains("hostile.mopt") && Catch::Contains("AnchorProposals") &&
                      Catch::Contains("anchor_sizes"));
}

TEST_CASE("AnchorProposals.strides = 2^31-1 is refused at load (it overflowed the kernel)") {
  TinyGraph t;
  auto& a = std::get<AnchorProposalsAttrs>(t.node_of(OpType::AnchorProposals).attrs);
  a.strides[0] = std::numeric_limits<int32_t>::max();
  CHECK_THAT(load_error(t.edited()),
             Catch::Contains("AnchorProposals") && Catch::Contains("strides"));
}

TEST_CASE(
    "MultiLevelRoIAlign.sampling_ratio >= 46341 is refused at load (int overflow, endless run)") {
  for (int sr : {46341, 1 << 30, 17, -2}) {
    TinyGraph t;
    std::get<MultiLevelRoIAlignAttrs>(t.node_of(OpType::MultiLevelRoIAlign).attrs).sampling_ratio =
        sr;
    INFO("sampling_ratio " << sr);
    CHECK_THAT(load_error(t.edited()),
               Catch::Contains("MultiLevelRoIAlign") && Catch::Contains("sampling_ratio"));
  }
}

TEST_CASE("other out-of-range and non-finite head attributes are refused, naming the attribute") {
  struct Case {
    const char* attribute;
    std::function<void(TinyGraph&)> edit;
  };
  const std::vector<Case> cases = {
      {"ratios",
       [](TinyGraph& t) {
         std::get<AnchorProposalsAttrs>(t.node_of(OpType::AnchorProposals).attrs).ratios[0] = kNaN;
       }},
      {"pre_nms_top_k",
       [](TinyGraph& t) {
         std::get<AnchorProposalsAttrs>(t.node_of(OpType::AnchorProposals).attrs).pre_nms_top_k =
             1 << 30;
       }},
      {"delta_clamp",
       [](TinyGraph& t) {
         std::get<AnchorProposalsAttrs>(t.node_of(OpType::AnchorProposals).attrs).delta_clamp =
             kInf;
       }},
      {"nms_iou",
       [](TinyGraph& t) {
         std::get<DetectionOutputAttrs>(t.node_of(OpType::DetectionOutput).attrs).nms_iou = kNaN;
       }},
      {"score_threshold",
       [](TinyGraph& t) {
         std::get<DetectionOutputAttrs>(t.node_of(OpType::DetectionOutput).attrs).score_threshold =
             kNaN;
       }},
      {"box_weights",
       [](TinyGraph& t) {
         std::get<DetectionOutputAttrs>(t.node_of(OpType::DetectionOutput).attrs).box_weights[2] =
             kHuge;
       }},
      {"output size",
       [](TinyGraph& t) {
         std::get<MultiLevelRoIAlignAttrs>(t.node_of(OpType::MultiLevelRoIAlign).attrs).output_h =
             1 << 20;
       }},
      {"canonical_size",
       [](TinyGraph& t) {
         std::get<MultiLevelRoIAlignAttrs>(t.node_of(OpType::MultiLevelRoIAlign).attrs)
             .canonical_size = kInf;
       }},
      {"epsilon",
       [](TinyGraph& t) {
         std::get<BatchNormAttrs>(t.node_of(OpType::BatchNorm).attrs).epsilon = kNaN;
       }},
  };
  for (const auto& c : cases) {
    TinyGraph t;
    c.edit(t);
    INFO(c.attribute);
    CHECK_THAT(load_error(t.edited()),
               Catch::Contains("hostile.mopt") && Catch::Contains(c.attribute));
  }
}

TEST_CASE(
    "a backbone BatchNorm weight of 3.4e38 spreads NaN: every kernel runs it to a safe result") {
  TinyGraph t;
  Node& bn = t.node_of(OpType::BatchNorm);
  TensorInfo& gamma = t.graph.tensors[bn.inputs[1]];
  gamma.owned =
      std::make_shared<std::vector<float>>(gamma.f32(), gamma.f32() + gamma.num_elements());
  (*gamma.owned)[0] = kHuge;
  gamma.data = gamma.owned->data();
  const auto bytes = t.edited();
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> dist(-2.f, 2.f);
  for (bool reference : {false, true}) {
    for (const std::string& isa : reference ? std::vector<std::string>{""} : isas()) {
      LoadOptions lo;
      lo.reference_kernels = reference;
      lo.isa = isa;
      auto model = Model::load_from_memory(bytes.data(), bytes.size(), "nan.mopt", lo);
      Session s(model, {2});
      TensorView in = s.input("image");
      float* x = s.input_data("image");
      for (int64_t i = 0; i < in.num_elements(); ++i) x[i] = dist(rng);
      INFO((reference ? std::string("reference") : isa));
      REQUIRE_NOTHROW(s.run());
      // The premise: the overflow did spread (the stem's output is no longer finite; how far NaN
      // gets beyond it depends on the kernel's handling of padding and on the input).
      const TensorView head = s.output("backbone.stem");
      int64_t non_finite = 0;
      for (int64_t i = 0; i < head.num_elements(); ++i) non_finite += !std::isfinite(head.f32()[i]);
      CHECK(non_finite > 0);
      // The documented rule: NaN boxes are dropped, so whatever comes out is finite.
      CHECK(boxes_finite(s.output("rpn.proposals")));
      CHECK(boxes_finite(s.output("det_boxes")));
      const TensorView scores = s.output("det_scores");
      for (int64_t i = 0; i < scores.num_elements(); ++i) CHECK(std::isfinite(scores.f32()[i]));
    }
  }
  // The whole pipeline: a frame comes out, or fusion refuses the non-finite masks by name; never a
  // crash.
  auto model = Model::load_from_memory(bytes.data(), bytes.size(), "nan.mopt");
  Pipeline p(model);
  cv::Mat bgr(60, 120, CV_8UC3);
  cv::randu(bgr, 0, 255);
  try {
    PanopticFrame f = p.step(bgr);
    CHECK(f.class_map.rows == 60);
  } catch (const Error& e) {
    CHECK_THAT(std::string(e.what()), Catch::Contains("non-finite"));
  }
}

TEST_CASE("RoIAlign: NaN, infinite and huge boxes give zeros or finite values on every kernel") {
  MultiLevelRoIAlignAttrs a;
  a.strides = {4, 8};
  a.output_h = a.output_w = 7;
  const std::vector<std::vector<float>> boxes = {{kNaN, 0, 10, 10},
                                                 {0, kNaN, 10, 10},
                                                 {0, 0, kInf, 10},
                                                 {-kInf, -kInf, kInf, kInf},
                                                 {-kHuge, -kHuge, kHuge, kHuge},
                                                 {0, 0, kHuge, kHuge},
                                                 {1e30f, 1e30f, 2e30f, 2e30f},
                                                 {5, 5, 30, 40}};
  const int R = static_cast<int>(boxes.size());
  std::vector<float> flat;
  for (const auto& b : boxes) flat.insert(flat.end(), b.begin(), b.end());
  for (int sr : {2, 0}) {
    a.sampling_ratio = sr;
    test::OpHarness h;
    const int bx = h.input("boxes", {R, 4});
    const int f0 = h.input("p4", {1, 16, 32, 8});
    const int f1 = h.input("p8", {1, 8, 16, 8});
    h.node("roi", a, {bx, f0, f1});
    const auto feat0 = test::random_floats(16 * 32 * 8, 1),
               feat1 = test::random_floats(8 * 16 * 8, 2);
    std::vector<KernelConfig> configs;
    KernelConfig ref;
    ref.reference = true;
    configs.push_back(ref);
    for (const auto& isa : isas()) {
      KernelConfig c;
      c.isa = kernels::parse_isa(isa);
      configs.push_back(c);
    }
    for (const auto& cfg : configs) {
      INFO("sampling_ratio " << sr << (cfg.reference ? " reference" : " fast"));
      const auto start = std::chrono::steady_clock::now();
      const auto out = h.run(cfg, {flat, feat0, feat1});
      // The adaptive grid is capped by the feature map: a 1e30 box does not ask for 1e29 samples.
      CHECK(std::chrono::steady_clock::now() - start < std::chrono::seconds(5));
      const size_t per_box = 7 * 7 * 8;
      for (int r = 0; r < R; ++r) {
        bool finite = true, zero = true;
        for (size_t k = 0; k < per_box; ++k) {
          const float v = out[0].f32[r * per_box + k];
          finite = finite && std::isfinite(v);
          zero = zero && v == 0.f;
        }
        INFO("box " << r);
        CHECK(finite);
        if (r < 4) CHECK(zero);  // a non-finite coordinate: not sampled
      }
    }
  }
}

TEST_CASE("RoIAlign: a finite box whose size overflows to inf samples NaN positions safely") {
  // Stride 1: x2 - x1 = 3.4e38 - (-3.4e38) = inf, so bin_w = inf and the first sample sits at
  // start + 0 * inf = NaN. axis_sample() let NaN through (`v < -1 || v > size`) and
  // static_cast<int>(NaN) indexed far outside the map: the segfault of issue 20.
  using kernels::reference::axis_sample;
  CHECK_FALSE(axis_sample(kNaN, 10).valid);
  CHECK_FALSE(axis_sample(kInf, 10).valid);
  CHECK_FALSE(axis_sample(-kInf, 10).valid);
  CHECK(axis_sample(10.f, 10).valid);
  CHECK_FALSE(axis_sample(10.5f, 10).valid);
  MultiLevelRoIAlignAttrs a;
  a.strides = {1};
  a.output_h = a.output_w = 7;
  for (int sr : {2, 0}) {
    a.sampling_ratio = sr;
    test::OpHarness h;
    const int bx = h.input("boxes", {2, 4});
    const int f0 = h.input("p1", {1, 12, 20, 16});
    h.node("roi", a, {bx, f0});
    const std::vector<float> boxes{-kHuge, 0, kHuge, 10, 0, -kHuge, 10, kHuge};
    const auto feat = test::random_floats(12 * 20 * 16, 9);
    std::vector<KernelConfig> configs(1);
    configs[0].reference = true;
    for (const auto& isa : isas()) {
      KernelConfig c;
      c.isa = kernels::parse_isa(isa);
      configs.push_back(c);
    }
    for (const auto& cfg : configs) {
      const auto out = h.run(cfg, {boxes, feat});
      for (float v : out[0].f32) CHECK(std::isfinite(v));
    }
  }
}

TEST_CASE("AnchorProposals and DetectionOutput drop NaN data and never pass it on") {
  AnchorProposalsAttrs a;
  a.strides = {4};
  a.anchor_sizes = {16};
  a.ratios = {0.5f, 1.f, 2.f};
  a.pre_nms_top_k = a.post_nms_top_k = a.max_proposals = 200;
  a.image_h = 64;
  a.image_w = 64;
  test::OpHarness h;
  const int obj = h.input("obj", {1, 16, 16, 3});
  const int del = h.input("del", {1, 16, 16, 12});
  h.node("rpn", a, {obj, del});
  auto logits = test::random_floats(16 * 16 * 3, 3, -4, 4);
  auto deltas = test::random_floats(16 * 16 * 12, 4, -1, 1);
  // Every third logit NaN (the sort must stay a strict weak order), some deltas NaN or huge.
  for (size_t i = 0; i < logits.size(); i += 3) logits[i] = kNaN;
  for (size_t i = 1; i < deltas.size(); i += 7) deltas[i] = kNaN;
  for (size_t i = 2; i < deltas.size(); i += 11) deltas[i] = kHuge;
  for (size_t i = 3; i < deltas.size(); i += 13) deltas[i] = -kInf;
  std::vector<KernelConfig> configs(2);
  configs[0].reference = true;
  configs[1].isa = kernels::default_isa();
  std::vector<std::vector<float>> results;
  for (const auto& cfg : configs) {
    const auto out = h.run(cfg, {logits, deltas});
    const int64_t n = out[0].shape[0];
    CHECK(n > 0);
    for (int64_t i = 0; i < n * 4; ++i) CHECK(std::isfinite(out[0].f32[i]));
    for (int64_t i = 0; i < n; ++i) CHECK(std::isfinite(out[1].f32[i]));
    results.push_back(std::vector<float>(out[0].f32.begin(), out[0].f32.begin() + n * 4));
  }
  CHECK(results[0] == results[1]);  // the reference and the fast kernel agree on the rule

  DetectionOutputAttrs d;
  d.num_classes = 3;
  d.score_threshold = 0.1f;
  d.image_h = d.image_w = 64;
  test::OpHarness g;
  const int props = g.input("props", {6, 4});
  const int cls = g.input("cls", {6, 3});
  const int dl = g.input("dl", {6, 12});
  g.node("det", d, {props, cls, dl});
  const std::vector<float> p{kNaN, 0, 10, 10, 0, 0, kInf, 10, 0,     0,     20,   20,
                             5,    5, 30, 30, 1, 1, 8,    8,  -kInf, -kInf, kInf, kInf};
  std::vector<float> c = test::random_floats(18, 5, -1, 1);
  c[4] = kNaN;
  std::vector<float> dd = test::random_floats(72, 6, -0.5, 0.5);
  dd[40] = kNaN;
  dd[50] = kHuge;
  for (const auto& cfg : configs) {
    const auto out = g.run(cfg, {p, c, dd});
    const int64_t n = out[0].shape[0];
    for (int64_t i = 0; i < n * 4; ++i) CHECK(std::isfinite(out[0].f32[i]));
    for (int64_t i = 0; i < n; ++i) CHECK(std::isfinite(out[1].f32[i]));
  }
}

TEST_CASE("a node whose FLOP count is beyond any run is refused at load") {
  // Every shape is within the loader's limits (2^36 elements), but 2 * 2^26 * 2^10 * 2^10 = 1.4e14
  // FLOPs per run is past the 1e14 limit: refused by name instead of an endless run.
  test::GraphBuilder b;
  const int x = b.input("x", {int64_t{1} << 26, 1024});
  const int w = b.constant("fc.weight", {1024, 1024});
  const int y = b.node("fc", LinearAttrs{}, {x, w, -1});
  b.output(y);
  CHECK_THAT(load_error(b.bytes()), Catch::Contains("'fc'") && Catch::Contains("FLOPs"));
}
