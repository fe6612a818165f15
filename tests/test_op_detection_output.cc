// DetectionOutput: hand-computed cases, torchvision 0.14 RoIHeads.postprocess_detections parity
// (numbers from tests/fixtures/instance/torchvision_cases.py), fast vs reference, and infer's
// checks.
#include <catch2/catch.hpp>

#include "kernels/isa.h"
#include "op_test_util.h"

using namespace mopt;
using namespace mopt::test;

namespace {

struct Result {
  std::vector<int64_t> shape;
  std::vector<float> boxes, scores;
  std::vector<int32_t> classes;
};

Result run_det(const DetectionOutputAttrs& a, const std::vector<float>& props,
               const std::vector<float>& logits, const std::vector<float>& deltas,
               const KernelConfig& cfg, int64_t max_r = -1) {
  OpHarness h;
  const int64_t R = static_cast<int64_t>(props.size() / 4), K = a.num_classes;
  const int64_t M = max_r < 0 ? std::max<int64_t>(R, 1) : max_r;
  int p = h.input("p", {M, 4}, DType::F32, 0);
  int l = h.input("l", {M, K}, DType::F32, 0);
  int d = h.input("d", {M, 4 * K}, DType::F32, 0);
  h.node("det", a, {p, l, d});
  auto out = h.run(cfg, {props, logits, deltas}, {{R, 4}, {R, K}, {R, 4 * K}});
  REQUIRE(out[1].shape == std::vector<int64_t>{out[0].shape[0]});
  REQUIRE(out[2].shape == std::vector<int64_t>{out[0].shape[0]});
  return {out[0].shape, out[0].f32, out[1].f32, out[2].i32};
}

KernelConfig ref_cfg() {
  KernelConfig c;
  c.reference = true;
  return c;
}

DetectionOutputAttrs attrs(int K, float thr, int max_det, int h, int w) {
  DetectionOutputAttrs a;
  a.num_classes = K;
  a.score_threshold = thr;
  a.max_detections = max_det;
  a.image_h = h;
  a.image_w = w;
  return a;
}

}  // namespace

TEST_CASE("detection_output: hand-computed softmax, threshold, NMS and labels") {
  const float l3 = std::log(3.f);
  // K = 3 (background + 2 things). RoI 0: softmax(0, ln3, -inf-ish) -> class 1 with 0.75.
  // RoI 1: same box shifted by 1 px, class 1 with 0.6 -> IoU 81/119 > 0.5: suppressed.
  // RoI 2: class 2 with 0.6 on the same box as RoI 1: another class, kept.
  // RoI 3: best foreground score 0.4 < 0.5: dropped.
  const std::vector<float> props{0, 0, 10, 10, 1, 1, 11, 11, 1, 1, 11, 11, 30, 30, 40, 40};
  const float l15 = std::log(1.5f);
  const std::vector<float> logits{0, l3,  -30, 0, l15, -30,
                                  0, -30, l15, 0, -30, std::log(2.f / 3.f)};
  const std::vector<float> deltas(4 * 3 * 4, 0.f);
  for (const auto& cfg : all_configs()) {
    auto r = run_det(attrs(3, 0.5f, 10, 50, 50), props, logits, deltas, cfg);
    REQUIRE(r.shape == std::vector<int64_t>{2, 4});
    CHECK(r.scores[0] == Approx(0.75f));
    CHECK(r.scores[1] == Approx(0.6f));
    CHECK(r.classes == std::vector<int32_t>{0, 1});
    const std::vector<float> want{0, 0, 10, 10, 1, 1, 11, 11};
    for (int i = 0; i < 8; ++i) CHECK(r.boxes[i] == Approx(want[i]));
    // max_detections = 1 truncates to the best.
    r = run_det(attrs(3, 0.5f, 1, 50, 50), props, logits, deltas, cfg);
    REQUIRE(r.shape == std::vector<int64_t>{1, 4});
    CHECK(r.classes[0] == 0);
    // Clipping: image 8 x 9 (h, w) clips box 0 to (0,0,9,8).
    r = run_det(attrs(3, 0.5f, 10, 8, 9), props, logits, deltas, cfg);
    CHECK(r.boxes[2] == 9.f);
    CHECK(r.boxes[3] == 8.f);
  }
}

TEST_CASE("detection_output: torchvision RoIHeads.postprocess_detections parity") {
  const std::vector<float> props = {1.f,  1.f,  10.f, 8.f,  2.f, 1.f, 11.f, 9.f,
                                    15.f, 5.f,  28.f, 19.f, 0.f, 0.f, 4.f,  4.f,
                                    20.f, 10.f, 31.f, 22.f, 5.f, 5.f, 6.f,  6.f};
  const std::vector<float> logits = {0.375f, 2.375f, 2.875f, 0.625f, -1.625f, 1.75f,
                                     1.f,    1.5f,   0.375f, 0.f,    -1.f,    -0.25f,
                                     0.75f,  3.625f, -1.75f, 1.75f,  2.125f,  2.625f,
                                     -0.75f, -1.5f,  -2.f,   0.75f,  -0.625f, 2.f};
  const std::vector<float> deltas = {
      0.125f,  -1.25f,  0.625f,  0.625f,  -1.125f, -0.25f,  -1.125f, 0.5f,    -0.5f,  1.375f,
      1.375f,  0.25f,   -0.875f, -1.125f, -0.25f,  -0.625f, 0.875f,  -1.75f,  1.875f, -1.625f,
      1.5f,    -0.375f, 1.f,     0.75f,   0.125f,  0.375f,  1.5f,    0.5f,    1.f,    -1.5f,
      1.375f,  0.75f,   0.5f,    0.25f,   1.f,     1.875f,  -0.5f,   -1.125f, -0.5f,  -1.25f,
      1.f,     -1.f,    -1.125f, 1.75f,   1.875f,  0.25f,   -0.375f, -0.25f,  1.f,    -1.875f,
      -1.625f, 1.625f,  2.f,     -0.125f, -1.625f, 0.f,     -0.875f, -0.f,    1.f,    0.875f,
      -0.25f,  0.25f,   0.5f,    -1.625f, -0.625f, 0.125f,  -1.125f, -0.875f, 0.625f, 1.125f,
      0.f,     -0.75f,  1.125f,  -1.125f, -0.5f,   1.875f,  0.375f,  0.125f,  0.625f, -0.5f,
      1.75f,   -1.625f, -0.5f,   -0.375f, -0.875f, -0.5f,   1.25f,   1.125f,  0.125f, 1.75f,
      -1.375f, -1.25f,  0.875f,  -0.125f, -1.875f, -1.375f};
  const std::vector<float> want_boxes = {
      1.35494518f, 0.f,        4.24505472f, 3.95000005f,   5.24385548f, 5.10771418f, 5.93114471f,
      5.86728621f, 20.6875f,   12.1857529f, 30.f,          20.f,        0.f,         1.78305125f,
      10.9743881f, 9.1419487f, 2.35368729f, 0.0526628494f, 13.3463125f, 9.34733677f};
  const std::vector<float> want_scores = {0.823450506f, 0.726079226f, 0.603532255f, 0.557408988f,
                                          0.437562972f};
  const std::vector<int32_t> want_classes{0, 2, 0, 1, 0};  // torchvision labels [1, 3, 1, 2, 1] - 1
  for (const auto& cfg : all_configs()) {
    auto r = run_det(attrs(4, 0.3f, 5, 20, 30), props, logits, deltas, cfg);
    REQUIRE(r.shape == std::vector<int64_t>{5, 4});
    for (size_t i = 0; i < want_boxes.size(); ++i)
      CHECK(r.boxes[i] == Approx(want_boxes[i]).margin(1e-4));
    for (size_t i = 0; i < want_scores.size(); ++i)
      CHECK(r.scores[i] == Approx(want_scores[i]).margin(1e-6));
    CHECK(r.classes == want_classes);
  }
}

TEST_CASE(
    "detection_output: fast kernel matches the reference (many candidates, ties, zero RoIs)") {
  int trial = 0;
  for (BoxConvention conv : {BoxConvention::Aligned, BoxConvention::LegacyPlusOne}) {
    for (int R : {0, 1, 37, 500}) {
      ++trial;
      const int K = 4;
      auto a = attrs(K, trial % 2 ? 0.05f : 0.3f, 100, 97, 131);
      a.convention = conv;
      a.nms_strict = trial % 3 != 0;
      std::mt19937 rng(trial);
      std::uniform_real_distribution<float> u(-10, 140);
      std::vector<float> props;
      for (int r = 0; r < R; ++r) {
        float x1 = u(rng), y1 = u(rng);
        props.insert(props.end(), {x1, y1, x1 + std::fabs(u(rng)) / 3, y1 + std::fabs(u(rng)) / 3});
      }
      auto logits = test::random_floats(static_cast<size_t>(R) * K, 7 * trial, -3, 3);
      // Ties: every fourth RoI repeats the previous one's logits.
      for (int r = 4; r < R; r += 4)
        for (int k = 0; k < K; ++k) logits[r * K + k] = logits[(r - 1) * K + k];
      auto deltas = test::random_floats(static_cast<size_t>(R) * 4 * K, 9 * trial, -1, 1);
      const auto want = run_det(a, props, logits, deltas, ref_cfg(), 500);
      if (R == 0) CHECK(want.shape == std::vector<int64_t>{0, 4});
      if (R == 500) CHECK(want.shape[0] == 100);  // more candidates than max_detections
      for (const KernelConfig& variant : fast_configs()) {
        INFO("trial " << trial << " kernel " << config_name(variant));
        const auto got = run_det(a, props, logits, deltas, variant, 500);
        REQUIRE(got.shape == want.shape);
        CHECK(got.boxes == want.boxes);
        CHECK(got.scores == want.scores);
        CHECK(got.classes == want.classes);
      }
    }
  }
}

TEST_CASE("detection_output: infer rejects bad attributes and shapes") {
  auto build = [](DetectionOutputAttrs a, std::vector<int64_t> p, std::vector<int64_t> l,
                  std::vector<int64_t> d, int lvar = 0) {
    OpHarness h;
    int ip = h.input("p", p, DType::F32, 0);
    int il = h.input("l", l, DType::F32, lvar);
    int id = h.input("d", d, DType::F32, 0);
    h.node("det", a, {ip, il, id});
  };
  auto ok = attrs(4, 0.5f, 100, 64, 64);
  CHECK_NOTHROW(build(ok, {10, 4}, {10, 4}, {10, 16}));
  CHECK_THROWS_AS(build(ok, {10, 4}, {10, 5}, {10, 16}), Error);      // logits not num_classes wide
  CHECK_THROWS_AS(build(ok, {10, 4}, {10, 4}, {10, 12}), Error);      // deltas not 4 * num_classes
  CHECK_THROWS_AS(build(ok, {10, 4}, {9, 4}, {10, 16}), Error);       // counts differ
  CHECK_THROWS_AS(build(ok, {10, 4}, {10, 4}, {10, 16}, -1), Error);  // variable dims differ
  auto bad = ok;
  bad.num_classes = 1;
  CHECK_THROWS_AS(build(bad, {10, 4}, {10, 1}, {10, 4}), Error);
  bad = ok;
  bad.box_weights = {10, 10, 5};
  CHECK_THROWS_AS(build(bad, {10, 4}, {10, 4}, {10, 16}), Error);
  bad = ok;
  bad.box_weights = {10, 0, 5, 5};
  CHECK_THROWS_AS(build(bad, {10, 4}, {10, 4}, {10, 16}), Error);
  bad = ok;
  bad.max_detections = 0;
  CHECK_THROWS_AS(build(bad, {10, 4}, {10, 4}, {10, 16}), Error);
  bad = ok;
  bad.nms_iou = -0.1f;
  CHECK_THROWS_AS(build(bad, {10, 4}, {10, 4}, {10, 16}), Error);
  bad = ok;
  bad.image_h = 0;
  CHECK_THROWS_AS(build(bad, {10, 4}, {10, 4}, {10, 16}), Error);
}
