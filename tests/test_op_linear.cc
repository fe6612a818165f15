// Linear: the reference on a hand-computed case, the packed GEMM against it for every ISA, and
// infer.
#include <catch2/catch.hpp>

#include "kernels/reference/linear.h"
#include "op_test_util.h"

using namespace mopt;
using namespace mopt::test;

namespace {

LinearAttrs attrs(Activation act = Activation::None, float slope = 0.01f) {
  LinearAttrs a;
  a.act.kind = act;
  a.act.leaky_slope = slope;
  return a;
}

}  // namespace

TEST_CASE("linear reference: hand-computed rows with bias and leaky relu") {
  kernels::reference::LinearParams p;
  p.n = 2;
  p.k = 3;
  p.m = 2;
  p.act = Activation::LeakyRelu;
  p.leaky_slope = 0.1f;
  std::vector<float> x{1, 2, 3, -1, 0, 1}, w{1, 0, -1, 2, 2, 2}, b{0, -20}, y(4);
  kernels::reference::linear(p, x.data(), w.data(), b.data(), y.data());
  // row 0: (1 - 3, 12 - 20) = (-2, -8) -> (-0.2, -0.8); row 1: (-2, 0 - 20) -> (-0.2, -2)
  CHECK(y[0] == Approx(-0.2f));
  CHECK(y[1] == Approx(-0.8f));
  CHECK(y[2] == Approx(-0.2f));
  CHECK(y[3] == Approx(-2.0f));
}

TEST_CASE("linear fast kernel matches the reference, flattening NHWC inputs and variable batches") {
  struct Case {
    std::vector<int64_t> xs;
    int64_t m;
    Activation act;
    bool bias;
    int variable_dim;
    int64_t actual_n;
  };
  std::vector<Case> cases{
      {{5, 7}, 1, Activation::None, true, -1, -1},
      {{13, 16}, 17, Activation::Relu, false, -1, -1},
      {{3, 7, 7, 17}, 40, Activation::LeakyRelu, true, -1, -1},  // K = 833 > one K chunk
      {{100, 7, 7, 8}, 176, Activation::None, true, 0, 37},      // variable batch
      {{100, 256}, 128, Activation::LeakyRelu, true, 0, 0},      // N = 0
      {{10, 256}, 96, Activation::Sigmoid, true, 0, 10},
      {{9, 40}, 240, Activation::Relu, true, -1, -1},      // 48-wide panels
      {{30, 50}, 60, Activation::None, false, -1, -1},     // one 64-wide panel, 60 valid
      {{7, 33}, 40, Activation::LeakyRelu, true, -1, -1},  // row pairs, odd rows
      {{25, 300}, 24, Activation::Relu, true, -1, -1},     // row pairs, K > 128
      {{5, 9}, 8, Activation::Sigmoid, true, -1, -1},      // row pairs
  };
  uint32_t seed = 7;
  for (const auto& c : cases) {
    OpHarness h;
    int64_t k = 1;
    for (size_t i = 1; i < c.xs.size(); ++i) k *= c.xs[i];
    int x = h.input("x", c.xs, DType::F32, c.variable_dim);
    int w = h.constant("w", {c.m, k}, test::random_floats(size_t(c.m * k), seed));
    int b = c.bias ? h.constant("b", {c.m}, test::random_floats(size_t(c.m), seed + 1)) : -1;
    h.node("fc", attrs(c.act), {x, w, b});
    auto shape = c.xs;
    if (c.actual_n >= 0) shape[0] = c.actual_n;
    std::vector<std::vector<float>> data{
        test::random_floats(size_t(test::count_of(shape)), seed + 2)};
    std::vector<std::vector<int64_t>> shapes;
    if (c.variable_dim == 0) shapes.push_back(shape);
    std::vector<OpHarness::Output> ref;
    INFO("case " << seed);
    CHECK(worst_fast_rel_diff(h, data, shapes, &ref) <= 2e-5);
    REQUIRE(ref[0].shape == std::vector<int64_t>{shape[0], c.m});
    seed += 10;
  }
}

TEST_CASE("linear infer rejects bad inputs") {
  auto make = [](std::vector<int64_t> xs, std::vector<int64_t> ws, int64_t bias = -1) {
    OpHarness h;
    int x = h.input("x", xs);
    int w = h.constant("w", ws, std::vector<float>(size_t(test::count_of(ws))));
    std::vector<int> in{x, w};
    if (bias >= 0) in.push_back(h.constant("b", {bias}, std::vector<float>(size_t(bias))));
    const Node& n = h.node("fc", attrs(), in);
    return h.graph.tensors[n.outputs[0]].shape;
  };
  CHECK(make({4, 2, 3, 5}, {8, 30}, 8) == std::vector<int64_t>{4, 8});
  CHECK_THROWS_AS(make({4, 2, 3, 5}, {8, 29}), Error);
  CHECK_THROWS_AS(make({4, 30}, {8, 30}, 7), Error);
  CHECK_THROWS_AS(make({30}, {8, 30}), Error);
  CHECK_THROWS_AS(make({4, 30}, {8, 30, 1}), Error);
  LinearAttrs bad = attrs();
  bad.act.kind = static_cast<Activation>(7);
  OpHarness h;
  int x = h.input("x", {2, 4});
  int w = h.constant("w", {3, 4}, std::vector<float>(12));
  CHECK_THROWS_AS(h.node("fc", bad, {x, w}), Error);
}
