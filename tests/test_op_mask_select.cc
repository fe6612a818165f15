// MaskSelect: hand-computed gather, fast vs reference, zero detections, and the checks.
#include <catch2/catch.hpp>

#include "kernels/isa.h"
#include "op_test_util.h"

using namespace mopt;
using namespace mopt::test;

namespace {

test::OpHarness::Output run_sel(int64_t D, int64_t H, int64_t W, int64_t K,
                                const std::vector<float>& x, const std::vector<float>& cls,
                                const KernelConfig& cfg, int64_t max_d = 8) {
  OpHarness h;
  int a = h.input("x", {max_d, H, W, K}, DType::F32, 0);
  int c = h.input("c", {max_d}, DType::I32, 0);
  h.node("sel", MaskSelectAttrs{}, {a, c});
  return h.run(cfg, {x, cls}, {{D, H, W, K}, {D}})[0];
}

}  // namespace

TEST_CASE("mask_select: channel label + 1, by hand, every kernel") {
  // x[d, 0, p, k] = 100 d + 10 p + k; classes 1 and 0 -> channels 2 and 1.
  std::vector<float> x;
  for (int d = 0; d < 2; ++d)
    for (int p = 0; p < 2; ++p)
      for (int k = 0; k < 3; ++k) x.push_back(100.f * d + 10.f * p + k);
  const auto cfgs = all_configs();
  for (const auto& cfg : cfgs) {
    auto out = run_sel(2, 1, 2, 3, x, {1, 0}, cfg);
    CHECK(out.shape == std::vector<int64_t>{2, 1, 2, 1});
    CHECK(out.f32 == std::vector<float>{2, 12, 101, 111});
    out = run_sel(0, 1, 2, 3, {}, {}, cfg);
    CHECK(out.shape == std::vector<int64_t>{0, 1, 2, 1});
    // A class without a channel is a run-time error, not a read out of bounds.
    CHECK_THROWS_AS(run_sel(2, 1, 2, 3, x, {2, 0}, cfg), Error);
    CHECK_THROWS_AS(run_sel(2, 1, 2, 3, x, {0, -1}, cfg), Error);
  }
}

TEST_CASE("mask_select: fast matches reference at 28x28") {
  const int64_t D = 7, K = 4;
  auto x = test::random_floats(D * 28 * 28 * K, 5);
  std::vector<float> cls{0, 1, 2, 2, 1, 0, 2};
  auto want = run_sel(D, 28, 28, K, x, cls, {kernels::Isa::Scalar, true});
  for (const KernelConfig& variant : fast_configs())
    CHECK(run_sel(D, 28, 28, K, x, cls, variant).f32 == want.f32);
  for (int64_t p = 0; p < 28 * 28; ++p) REQUIRE(want.f32[3 * 784 + p] == x[(3 * 784 + p) * K + 3]);
}

TEST_CASE("mask_select: infer rejects bad inputs") {
  auto build = [](std::vector<int64_t> xs, std::vector<int64_t> cs, DType ct = DType::I32,
                  int cvar = 0) {
    OpHarness h;
    int a = h.input("x", xs, DType::F32, 0);
    int c = h.input("c", cs, ct, cvar);
    h.node("sel", MaskSelectAttrs{}, {a, c});
  };
  CHECK_NOTHROW(build({8, 28, 28, 4}, {8}));
  CHECK_THROWS_AS(build({8, 28, 28, 4}, {8}, DType::F32), Error);
  CHECK_THROWS_AS(build({8, 28, 28, 4}, {7}), Error);
  CHECK_THROWS_AS(build({8, 28, 28, 4}, {8}, DType::I32, -1), Error);
  CHECK_THROWS_AS(build({8, 28, 28, 1}, {8}), Error);
  CHECK_THROWS_AS(build({8, 28, 28}, {8}), Error);
}
