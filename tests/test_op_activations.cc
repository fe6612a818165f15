// Relu, LeakyRelu, Sigmoid: hand-computed reference cases, the vector exp's accuracy, fast vs
// reference on every ISA, and infer's rejections.
#include <catch2/catch.hpp>
#include <cmath>

#include "kernels/cpu/activations.h"
#include "kernels/reference/activations.h"
#include "op_test_util.h"

using namespace mopt;
using namespace mopt::test;

TEST_CASE("Activation references on hand-computed values") {
  const std::vector<float> x{-2.f, -0.5f, 0.f, 0.5f, 3.f};
  std::vector<float> y(5);
  kernels::reference::relu(x.data(), y.data(), 5);
  CHECK(y == std::vector<float>{0.f, 0.f, 0.f, 0.5f, 3.f});
  kernels::reference::leaky_relu(x.data(), y.data(), 5, 0.01f);
  CHECK(y == std::vector<float>{-0.02f, -0.005f, 0.f, 0.5f, 3.f});
  kernels::reference::sigmoid(x.data(), y.data(), 5);
  // 1 / (1 + e^2) = 0.11920292, 1 / (1 + e^0.5) = 0.37754067.
  CHECK(y[0] == Approx(0.11920292).epsilon(1e-6));
  CHECK(y[1] == Approx(0.37754067).epsilon(1e-6));
  CHECK(y[2] == 0.5f);
  CHECK(y[3] == Approx(0.62245933).epsilon(1e-6));
  CHECK(y[4] == Approx(0.95257413).epsilon(1e-6));
}

TEST_CASE("Vector exp: relative error <= 1e-6 on [-87, 88] for every ISA") {
  const int64_t n = 200001;
  std::vector<float> x(n), y(n);
  for (int64_t i = 0; i < n; ++i) x[i] = -87.f + 175.f * static_cast<float>(i) / (n - 1);
  for (const KernelConfig& variant : fast_configs()) {
    INFO("kernel " << config_name(variant));
    kernels::cpu::exp_f32(variant.isa, x.data(), y.data(), n);
    double worst = 0;
    for (int64_t i = 0; i < n; ++i) {
      double e = std::exp(static_cast<double>(x[i]));
      worst = std::max(worst, std::fabs(y[i] - e) / e);
    }
    INFO("kernel " << config_name(variant) << " max rel error " << worst);
    CHECK(worst <= 1e-6);
  }
}

TEST_CASE("Activation fast kernels match the reference, in any shape and in place") {
  const Attributes attrs[] = {ReluAttrs{}, LeakyReluAttrs{0.2f}, SigmoidAttrs{}};
  for (const auto& a : attrs)
    for (int64_t C : {1, 7, 16, 17, 40, 176}) {
      OpHarness h;
      h.input("x", {2, 5, 3, C});
      h.node("act", a, {0});
      auto x = test::random_floats(2 * 5 * 3 * C, static_cast<uint32_t>(C), -12.f, 12.f);
      test::check_fast_matches_reference(h, MOPT_CASE("op " << a.index() << " C " << C), {x}, 1e-6,
                                         1e-7);
    }
  // In place: the session may give the output the input's buffer.
  for (const KernelConfig& variant : fast_configs()) {
    INFO("kernel " << config_name(variant));
    auto x = test::random_floats(40001, 5, -20.f, 20.f);
    std::vector<float> want(x.size()), y = x;
    kernels::reference::sigmoid(x.data(), want.data(), 40001);
    kernels::cpu::sigmoid(variant.isa, y.data(), y.data(), 40001, 2);
    expect_close(y, want, 1e-6, 1e-7);
  }
  for (const auto& op : {OpType::Relu, OpType::LeakyRelu, OpType::Sigmoid})
    CHECK(op_def(op).inplace_input == 0);
}

TEST_CASE("Sigmoid saturates without NaN at extreme inputs") {
  const std::vector<float> x{-1000.f, -100.f, -88.f, 88.f, 100.f, 1000.f};
  for (const KernelConfig& variant : fast_configs()) {
    INFO("kernel " << config_name(variant));
    std::vector<float> y(x.size());
    kernels::cpu::sigmoid(variant.isa, x.data(), y.data(), static_cast<int64_t>(x.size()), 1);
    for (size_t i = 0; i < x.size(); ++i) {
      CHECK(std::isfinite(y[i]));
      CHECK(y[i] == Approx(x[i] < 0 ? 0.f : 1.f).margin(1e-30));
    }
  }
}

TEST_CASE("Activations on a variable batch: N = 0 and N = 2 of at most 3") {
  OpHarness h;
  h.input("x", {3, 7}, DType::F32, 0);
  h.node("s", SigmoidAttrs{}, {0});
  CHECK(h.graph.tensors[h.graph.nodes.back().outputs[0]].variable_dim == 0);
  for (int64_t n : {0, 2}) {
    auto x = test::random_floats(n * 7, 2, -4.f, 4.f);
    const auto want =
        test::check_fast_matches_reference(h, MOPT_CASE("N " << n), {x}, 1e-5, 1e-6, {{n, 7}});
    CHECK(want[0].shape == std::vector<int64_t>{n, 7});
  }
}

TEST_CASE("Activation infer rejects bad inputs") {
  OpHarness h;
  int x = h.input("x", {2, 3});
  int xi = h.input("xi", {2, 3}, DType::I32);
  CHECK_THROWS_WITH(h.node("r", ReluAttrs{}, {xi}), Catch::Contains("f32"));
  CHECK_THROWS_WITH(h.node("r", SigmoidAttrs{}, {x, x}), Catch::Contains("1 input"));
  CHECK_THROWS_AS(h.node("r", ReluAttrs{}, {-1}), Error);
  CHECK_THROWS_WITH(h.node("l", LeakyReluAttrs{NAN}, {x}), Catch::Contains("slope"));
  CHECK_NOTHROW(h.node("l", LeakyReluAttrs{0.1f}, {x}));
}
