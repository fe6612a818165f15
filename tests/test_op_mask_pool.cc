// MaskPool: hand-computed soft pooling, fast vs reference (channel counts, zero detections),
// checks.
#include <catch2/catch.hpp>

#include "kernels/isa.h"
#include "op_test_util.h"

using namespace mopt;
using namespace mopt::test;

namespace {

test::OpHarness::Output run_pool(int64_t D, int64_t H, int64_t W, int64_t C,
                                 const std::vector<float>& mask, const std::vector<float>& feat,
                                 float eps, const KernelConfig& cfg, int64_t max_d = 8) {
  OpHarness h;
  int m = h.input("m", {max_d, 2 * H, 2 * W, 1}, DType::F32, 0);
  int f = h.input("f", {max_d, H, W, C}, DType::F32, 0);
  MaskPoolAttrs a;
  a.epsilon = eps;
  h.node("pool", a, {m, f});
  return h.run(cfg, {mask, feat}, {{D, 2 * H, 2 * W, 1}, {D, H, W, C}})[0];
}

}  // namespace

TEST_CASE("mask_pool: hand-computed weights sigmoid -> 2x2 max -> normalised sum") {
  // H = 1, W = 2: the left 2x2 block's max logit is 0 (w = 0.5), the right one's ln 3 (w = 0.75).
  const float l3 = std::log(3.f);
  const std::vector<float> mask{0, -9, -5, l3, -9, -9, -7, -1};  // [1, 2, 4, 1]
  const std::vector<float> feat{1, 0, 2, 0, 1, -4};              // [1, 1, 2, 3]
  for (const auto& cfg : all_configs()) {
    auto out = run_pool(1, 1, 2, 3, mask, feat, 0.f, cfg);
    CHECK(out.shape == std::vector<int64_t>{1, 3});
    CHECK(out.f32[0] == Approx(0.5f / 1.25f));
    CHECK(out.f32[1] == Approx(0.75f / 1.25f));
    CHECK(out.f32[2] == Approx((0.5f * 2 - 0.75f * 4) / 1.25f));
    // epsilon in the denominator: an all-background mask (w ~ 0) gives ~0, not NaN.
    auto empty = run_pool(1, 1, 2, 3, std::vector<float>(8, -200.f), feat, 1e-6f, cfg);
    CHECK(empty.f32[0] == Approx(0.f).margin(1e-6));
  }
}

TEST_CASE("mask_pool: fast matches reference (C = 1, 7, 16, 17, 40, 176, 256; D = 0 and > 1)") {
  int seed = 0;
  for (int64_t C : {1, 7, 16, 17, 40, 176, 256}) {
    for (int64_t D : {0, 1, 5}) {
      ++seed;
      auto mask = test::random_floats(D * 28 * 28, seed, -6, 6);
      auto feat = test::random_floats(D * 14 * 14 * C, 100 + seed, -3, 3);
      auto want = run_pool(D, 14, 14, C, mask, feat, 1e-6f, {kernels::Isa::Scalar, true});
      CHECK(want.shape == std::vector<int64_t>{D, C});
      for (const KernelConfig& variant : fast_configs()) {
        INFO("kernel " << config_name(variant));
        auto got = run_pool(D, 14, 14, C, mask, feat, 1e-6f, variant);
        CHECK(got.shape == want.shape);
        CHECK(test::max_rel_diff(got.f32, want.f32) <= 1e-5 + 1e-6);
      }
    }
  }
}

TEST_CASE("mask_pool: infer rejects bad inputs") {
  auto build = [](std::vector<int64_t> ms, std::vector<int64_t> fs, float eps = 1e-6f) {
    OpHarness h;
    int m = h.input("m", ms, DType::F32, 0);
    int f = h.input("f", fs, DType::F32, 0);
    MaskPoolAttrs a;
    a.epsilon = eps;
    h.node("pool", a, {m, f});
  };
  CHECK_NOTHROW(build({8, 28, 28, 1}, {8, 14, 14, 256}));
  CHECK_THROWS_AS(build({8, 28, 28, 2}, {8, 14, 14, 256}), Error);
  CHECK_THROWS_AS(build({8, 27, 28, 1}, {8, 14, 14, 256}), Error);
  CHECK_THROWS_AS(build({7, 28, 28, 1}, {8, 14, 14, 256}), Error);
  CHECK_THROWS_AS(build({8, 28, 28, 1}, {8, 14, 14}), Error);
  CHECK_THROWS_AS(build({8, 28, 28, 1}, {8, 14, 14, 256}, -1.f), Error);
}
