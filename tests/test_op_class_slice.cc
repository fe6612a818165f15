// ClassSlice: hand-computed slices, fast vs reference, zero detections, checks.
#include <catch2/catch.hpp>

#include "kernels/isa.h"
#include "op_test_util.h"

using namespace mopt;
using namespace mopt::test;

namespace {

test::OpHarness::Output run_slice(int64_t D, int64_t cols, int S, const std::vector<float>& x,
                                  const std::vector<float>& cls, const KernelConfig& cfg,
                                  int64_t max_d = 600) {
  OpHarness h;
  int a = h.input("x", {max_d, cols}, DType::F32, 0);
  int c = h.input("c", {max_d}, DType::I32, 0);
  ClassSliceAttrs attrs;
  attrs.slice_size = S;
  h.node("slice", attrs, {a, c});
  return h.run(cfg, {x, cls}, {{D, cols}, {D}})[0];
}

}  // namespace

TEST_CASE("class_slice: the slice of each detection's class, by hand") {
  // x [2, 6], slice 2, 3 things; classes 2 and 0.
  const std::vector<float> x{0, 1, 2, 3, 4, 5, 10, 11, 12, 13, 14, 15};
  for (const auto& cfg : all_configs()) {
    auto out = run_slice(2, 6, 2, x, {2, 0}, cfg);
    CHECK(out.shape == std::vector<int64_t>{2, 2});
    CHECK(out.f32 == std::vector<float>{4, 5, 10, 11});
    CHECK(run_slice(0, 6, 2, {}, {}, cfg).shape == std::vector<int64_t>{0, 2});
    CHECK_THROWS_AS(run_slice(2, 6, 2, x, {3, 0}, cfg), Error);
    CHECK_THROWS_AS(run_slice(2, 6, 2, x, {-1, 0}, cfg), Error);
  }
}

TEST_CASE("class_slice: fast matches reference (32 x 3 things, D = 1, 100, 600)") {
  for (int64_t D : {1, 100, 600}) {
    auto x = test::random_floats(D * 96, static_cast<uint32_t>(D));
    std::vector<float> cls;
    for (int64_t d = 0; d < D; ++d) cls.push_back(static_cast<float>((d * 7) % 3));
    auto want = run_slice(D, 96, 32, x, cls, {kernels::Isa::Scalar, true});
    for (const KernelConfig& variant : fast_configs())
      CHECK(run_slice(D, 96, 32, x, cls, variant).f32 == want.f32);
    REQUIRE(want.f32[32 * (D - 1)] == x[96 * (D - 1) + 32 * static_cast<int64_t>(cls[D - 1])]);
  }
}

TEST_CASE("class_slice: infer rejects bad inputs") {
  auto build = [](std::vector<int64_t> xs, std::vector<int64_t> cs, int S = 32,
                  DType ct = DType::I32) {
    OpHarness h;
    int a = h.input("x", xs, DType::F32, 0);
    int c = h.input("c", cs, ct, 0);
    ClassSliceAttrs attrs;
    attrs.slice_size = S;
    h.node("slice", attrs, {a, c});
  };
  CHECK_NOTHROW(build({100, 96}, {100}));
  CHECK_THROWS_AS(build({100, 95}, {100}), Error);
  CHECK_THROWS_AS(build({100, 96}, {99}), Error);
  CHECK_THROWS_AS(build({100, 96}, {100}, 0), Error);
  CHECK_THROWS_AS(build({100, 96}, {100}, 32, DType::F32), Error);
  CHECK_THROWS_AS(build({100, 16}, {100}), Error);
}
