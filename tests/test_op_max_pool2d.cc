// MaxPool2d: hand-computed cases (padding never wins), fast vs reference, infer's rejections.
#include <catch2/catch.hpp>
#include <cmath>

#include "op_test_util.h"

using namespace mopt;
using namespace mopt::test;

namespace {
MaxPool2dAttrs pool(int k, int s, Padding pad = {}) {
  MaxPool2dAttrs a;
  a.kernel_h = a.kernel_w = k;
  a.stride_h = a.stride_w = s;
  a.pad = pad;
  return a;
}
}  // namespace

TEST_CASE("MaxPool2d on hand-computed values") {
  const auto configs = all_configs();
  // 4x4 single channel, 2x2 stride 2.
  const std::vector<float> x{1, 5, 2, 0, -3, 4, 8, 1, 0, -1, -7, -2, 6, 2, -5, -6};
  {
    OpHarness h;
    h.input("x", {1, 4, 4, 1});
    h.node("p", pool(2, 2), {0});
    for (const auto& config : configs) {
      auto out = h.run(config, {x});
      CHECK(out[0].shape == std::vector<int64_t>{1, 2, 2, 1});
      CHECK(out[0].f32 == std::vector<float>{5, 8, 6, -2});
    }
  }
  {
    // 3x3 stride 2, pad 1 on all sides: all-negative corners must not pick up the padding.
    OpHarness h;
    h.input("x", {1, 4, 4, 1});
    h.node("p", pool(3, 2, Padding{1, 1, 1, 1}), {0});
    std::vector<float> neg(16);
    for (int i = 0; i < 16; ++i) neg[i] = -1.f - i;
    for (const auto& config : configs) {
      auto out = h.run(config, {neg});
      CHECK(out[0].shape == std::vector<int64_t>{1, 2, 2, 1});
      CHECK(out[0].f32 == std::vector<float>{-1, -2, -5, -6});
    }
  }
}

TEST_CASE("MaxPool2d fast kernel matches the reference") {
  struct Cfg {
    int kh, kw, sh, sw;
    Padding pad;
    int h, w;
  };
  const Cfg cfgs[] = {{2, 2, 2, 2, {}, 28, 28},
                      {3, 3, 2, 2, {0, 1, 1, 0}, 9, 7},
                      {3, 2, 1, 2, {1, 0, 2, 1}, 5, 11},
                      {2, 3, 3, 1, {1, 2, 0, 0}, 13, 5},
                      {1, 1, 2, 2, {}, 7, 7},
                      {3, 3, 1, 1, {1, 1, 1, 1}, 3, 3}};
  int iter = 0;
  for (int64_t C : {1, 7, 16, 17, 40, 176}) {
    const Cfg& c = cfgs[iter % 6];
    MaxPool2dAttrs a;
    a.kernel_h = c.kh, a.kernel_w = c.kw, a.stride_h = c.sh, a.stride_w = c.sw, a.pad = c.pad;
    OpHarness h;
    h.input("x", {2, c.h, c.w, C});
    h.node("p", a, {0});
    auto x = test::random_floats(2 * c.h * c.w * C, iter);
    test::check_fast_matches_reference(h, MOPT_CASE("C " << C << " cfg " << iter % 6), {x}, 0, 0);
    ++iter;
  }
}

TEST_CASE("MaxPool2d on a variable batch: N = 0 and N = 3 of at most 5 (28 -> 14)") {
  OpHarness h;
  h.input("x", {5, 28, 28, 1}, DType::F32, 0);
  h.node("p", pool(2, 2), {0});
  CHECK(h.graph.tensors[h.graph.nodes.back().outputs[0]].variable_dim == 0);
  for (int64_t n : {0, 3}) {
    auto x = test::random_floats(n * 28 * 28, 4);
    const auto want =
        test::check_fast_matches_reference(h, MOPT_CASE("N " << n), {x}, 0, 0, {{n, 28, 28, 1}});
    REQUIRE(want[0].shape == std::vector<int64_t>{n, 14, 14, 1});
  }
}

TEST_CASE("MaxPool2d infer rejects bad attributes") {
  OpHarness h;
  int x = h.input("x", {1, 4, 4, 3});
  int r3 = h.input("r3", {4, 4, 3});
  CHECK_THROWS_WITH(h.node("p", pool(0, 1), {x}), Catch::Contains("kernel"));
  CHECK_THROWS_WITH(h.node("p", pool(2, 0), {x}), Catch::Contains("strides"));
  CHECK_THROWS_WITH(h.node("p", pool(2, 2, Padding{-1, 0, 0, 0}), {x}), Catch::Contains("pads"));
  CHECK_THROWS_WITH(h.node("p", pool(2, 2, Padding{0, 0, 2, 0}), {x}), Catch::Contains("smaller"));
  CHECK_THROWS_WITH(h.node("p", pool(5, 1), {x}), Catch::Contains("larger"));
  CHECK_THROWS_WITH(h.node("p", pool(2, 2), {r3}), Catch::Contains("rank 4"));
  auto outs = h.node("p", pool(3, 2, Padding{0, 0, 1, 1}), {x}).outputs;
  CHECK(h.graph.tensors[outs[0]].shape == std::vector<int64_t>{1, 2, 2, 3});
}
