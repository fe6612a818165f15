// Softmax (last axis) and ArgMax (last axis, int32, first maximum wins): hand-computed cases, fast
// vs reference, variable batch, infer's rejections. ArgMax lives in its own file below.
#include <catch2/catch.hpp>
#include <cmath>

#include "op_test_util.h"

using namespace mopt;
using namespace mopt::test;

TEST_CASE("Softmax on hand-computed values, stable for large logits") {
  OpHarness h;
  h.input("x", {2, 3});
  h.node("s", SoftmaxAttrs{}, {0});
  // Row 0: softmax(0, ln 2, ln 5) = (1, 2, 5) / 8. Row 1: huge logits must not overflow.
  const std::vector<float> x{0.f, std::log(2.f), std::log(5.f), 1000.f, 1000.f, 998.f};
  const float e2 = std::exp(-2.f);
  const std::vector<float> want{0.125f, 0.25f, 0.625f, 1 / (2 + e2), 1 / (2 + e2), e2 / (2 + e2)};
  const auto configs = all_configs();
  for (const auto& config : configs) {
    auto out = h.run(config, {x});
    CHECK(out[0].shape == std::vector<int64_t>{2, 3});
    expect_close(out[0].f32, want, 1e-6, 1e-7);
  }
}

TEST_CASE("Softmax fast kernel matches the reference") {
  for (int64_t C : {1, 7, 16, 17, 40, 176}) {
    OpHarness h;
    h.input("x", {2, 3, 5, C});
    h.node("s", SoftmaxAttrs{3}, {0});
    auto x = test::random_floats(2 * 3 * 5 * C, static_cast<uint32_t>(C), -10.f, 10.f);
    test::check_fast_matches_reference(h, MOPT_CASE("C " << C), {x}, 1e-5, 1e-7);
  }
}

TEST_CASE("Softmax on a variable batch: N = 0 and N = 5 of at most 8") {
  OpHarness h;
  h.input("x", {8, 4}, DType::F32, 0);
  h.node("s", SoftmaxAttrs{-1}, {0});
  CHECK(h.graph.tensors[h.graph.nodes.back().outputs[0]].variable_dim == 0);
  for (int64_t n : {0, 5}) {
    auto x = test::random_floats(n * 4, 9, -3.f, 3.f);
    const auto want =
        test::check_fast_matches_reference(h, MOPT_CASE("N " << n), {x}, 1e-5, 1e-6, {{n, 4}});
    REQUIRE(want[0].shape == std::vector<int64_t>{n, 4});
  }
}

TEST_CASE("Softmax infer rejects bad axes and inputs") {
  OpHarness h;
  int x = h.input("x", {2, 3});
  int xi = h.input("xi", {2, 3}, DType::I32);
  int xv = h.input("xv", {5}, DType::F32, 0);
  CHECK_THROWS_WITH(h.node("s", SoftmaxAttrs{0}, {x}), Catch::Contains("last axis"));
  CHECK_THROWS_WITH(h.node("s", SoftmaxAttrs{2}, {x}), Catch::Contains("last axis"));
  CHECK_THROWS_WITH(h.node("s", SoftmaxAttrs{}, {xi}), Catch::Contains("f32"));
  CHECK_THROWS_WITH(h.node("s", SoftmaxAttrs{}, {xv}), Catch::Contains("variable"));
  CHECK_THROWS_AS(h.node("s", SoftmaxAttrs{}, {x, x}), Error);
  CHECK_NOTHROW(h.node("s", SoftmaxAttrs{1}, {x}));
}
