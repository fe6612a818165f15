// BatchNorm (Plain and InPlaceABN): reference on hand/PyTorch-computed cases, fast vs reference on
// every ISA, and infer's rejections.
#include <catch2/catch.hpp>
#include <cmath>

#include "kernels/reference/batch_norm.h"
#include "op_test_util.h"

namespace {

using namespace mopt;
using namespace mopt::test;
using mopt::kernels::Isa;

// x [shape], per-channel parameters from fixed seeds; var in [0.1, 2].
void build(OpHarness& h, std::vector<int64_t> shape, BatchNormAttrs attrs, int variable_dim = -1,
           uint32_t seed = 1) {
  const int64_t C = shape.back();
  int x = h.input("x", shape, DType::F32, variable_dim);
  int g = h.constant("gamma", {C}, test::random_floats(C, seed + 1, -2.f, 2.f));
  int b = h.constant("beta", {C}, test::random_floats(C, seed + 2));
  int m = h.constant("mean", {C}, test::random_floats(C, seed + 3));
  int v = h.constant("var", {C}, test::random_floats(C, seed + 4, 0.1f, 2.f));
  h.node("bn", attrs, {x, g, b, m, v});
}

}  // namespace

TEST_CASE("BatchNorm reference: InPlaceABN + leaky and Plain match PyTorch") {
  // Expected values from PyTorch 1.13: scale = (|g| + eps) / sqrt(v + eps), shift = b - m * scale,
  // leaky_relu(x * scale + shift, 0.01); and F.batch_norm(x, m, v, g, b, eps) for Plain.
  const std::vector<float> g{0.5f, -2.f, 1.5f}, b{0.1f, -0.2f, 0.3f}, m{1.f, -1.f, 0.5f},
      v{4.f, 0.25f, 1.f};
  const std::vector<float> x{2.f, 0.f, -1.f, -3.f, 1.f, 0.5f};
  kernels::reference::BatchNormParams p;
  p.rows = 2, p.channels = 3, p.epsilon = 1e-3f;
  std::vector<float> y(6);

  p.mode = BatchNormMode::InPlaceABN, p.act = Activation::LeakyRelu, p.leaky_slope = 0.01f;
  kernels::reference::batch_norm(p, x.data(), g.data(), b.data(), m.data(), v.data(), y.data());
  const std::vector<float> iabn{0.350468695f,    3.79401994f, -0.0195037499f,
                                -0.00901874807f, 7.78804016f, 0.300000012f};
  for (int i = 0; i < 6; ++i) CHECK(y[i] == Approx(iabn[i]).epsilon(1e-6));

  p.mode = BatchNormMode::Plain, p.act = Activation::None;
  kernels::reference::batch_norm(p, x.data(), g.data(), b.data(), m.data(), v.data(), y.data());
  const std::vector<float> bn{0.349968761f,  -4.19202423f, -1.9488759f,
                              -0.899875045f, -8.18404865f, 0.300000012f};
  for (int i = 0; i < 6; ++i) CHECK(y[i] == Approx(bn[i]).epsilon(1e-6));
}

TEST_CASE("BatchNorm reference: hand-computed Plain + Relu") {
  // gamma 2, beta 1, mean 3, var 3, eps 1: scale = 2 / 2 = 1, shift = 1 - 3 = -2.
  OpHarness h;
  int x = h.input("x", {1, 1, 3, 1});
  int g = h.constant("g", {1}, {2.f}), b = h.constant("b", {1}, {1.f}),
      m = h.constant("m", {1}, {3.f}), v = h.constant("v", {1}, {3.f});
  BatchNormAttrs a;
  a.epsilon = 1.f;
  a.act.kind = Activation::Relu;
  h.node("bn", a, {x, g, b, m, v});
  for (const auto& config : {kReference, fast(Isa::Scalar)}) {
    auto out = h.run(config, {{1.f, 2.5f, 5.f}});
    CHECK(out[0].f32 == std::vector<float>{0.f, 0.5f, 3.f});
  }
}

TEST_CASE("BatchNorm fast kernels match the reference") {
  const Activation acts[] = {Activation::None, Activation::Relu, Activation::LeakyRelu,
                             Activation::Sigmoid};
  int iter = 0;
  for (int64_t C : {1, 7, 16, 17, 40, 176})
    for (auto mode : {BatchNormMode::Plain, BatchNormMode::InPlaceABN}) {
      BatchNormAttrs a;
      a.mode = mode;
      a.epsilon = mode == BatchNormMode::InPlaceABN ? 1e-3f : 1e-5f;
      a.act.kind = acts[iter % 4];
      a.act.leaky_slope = 0.1f;
      OpHarness h;
      build(h, {2, 5, 7, C}, a, -1, iter);
      auto x = test::random_floats(2 * 5 * 7 * C, 100 + iter, -3.f, 3.f);
      auto ref = h.run(kReference, {x});
      for (const KernelConfig& variant : fast_configs()) {
        INFO("C " << C << " mode " << int(mode) << " act " << int(a.act.kind) << " kernel "
                  << config_name(variant));
        auto out = h.run(variant, {x}, {}, 2);
        CHECK(out[0].shape == ref[0].shape);
        expect_close(out[0].f32, ref[0].f32);
      }
      ++iter;
    }
}

TEST_CASE("BatchNorm on a variable batch: N = 0 and N = 3 of at most 5") {
  BatchNormAttrs a;
  a.mode = BatchNormMode::InPlaceABN;
  a.act.kind = Activation::LeakyRelu;
  OpHarness h;
  build(h, {5, 3, 3, 17}, a, 0);
  CHECK(h.graph.tensors[h.graph.nodes.back().outputs[0]].variable_dim == 0);
  for (int64_t n : {0, 3}) {
    auto x = test::random_floats(n * 3 * 3 * 17, 7);
    const auto ref = test::check_fast_matches_reference(h, MOPT_CASE("N " << n), {x}, 1e-5, 1e-6,
                                                        {{n, 3, 3, 17}});
    REQUIRE(ref[0].shape == std::vector<int64_t>{n, 3, 3, 17});
  }
}

TEST_CASE("BatchNorm runs in place") { CHECK(op_def(OpType::BatchNorm).inplace_input == 0); }

TEST_CASE("BatchNorm infer rejects bad inputs and attributes") {
  BatchNormAttrs a;
  {
    OpHarness h;
    int x = h.input("x", {1, 2, 2, 4});
    int g = h.constant("g", {3}, {1, 1, 1});  // wrong channel count
    int c4 = h.constant("c", {4}, {1, 1, 1, 1});
    CHECK_THROWS_WITH(h.node("bn", a, {x, g, c4, c4, c4}), Catch::Contains("gamma"));
    CHECK_THROWS_AS(h.node("bn", a, {x, c4, c4, c4}), Error);      // 4 inputs
    CHECK_THROWS_AS(h.node("bn", a, {x, -1, c4, c4, c4}), Error);  // absent gamma
    int act = h.input("act", {4});
    CHECK_THROWS_WITH(h.node("bn", a, {x, act, c4, c4, c4}), Catch::Contains("constant"));
    BatchNormAttrs neg = a;
    neg.epsilon = -1.f;
    CHECK_THROWS_WITH(h.node("bn", neg, {x, c4, c4, c4, c4}), Catch::Contains("epsilon"));
    int zero_var = h.constant("zv", {4}, {1, 0, 1, 1});
    BatchNormAttrs no_eps = a;
    no_eps.epsilon = 0.f;
    CHECK_THROWS_WITH(h.node("bn", no_eps, {x, c4, c4, c4, zero_var}),
                      Catch::Contains("channel 1"));
    BatchNormAttrs bad_act = a;
    bad_act.act.kind = static_cast<Activation>(9);
    CHECK_THROWS_WITH(h.node("bn", bad_act, {x, c4, c4, c4, c4}), Catch::Contains("activation"));
    int xi = h.input("xi", {1, 2, 2, 4}, DType::I32);
    CHECK_THROWS_WITH(h.node("bn", a, {xi, c4, c4, c4, c4}), Catch::Contains("f32"));
    int xv = h.input("xv", {4}, DType::F32, 0);  // the channel dimension is the variable one
    CHECK_THROWS_WITH(h.node("bn", a, {xv, c4, c4, c4, c4}), Catch::Contains("channel dimension"));
    CHECK_NOTHROW(h.node("bn", a, {x, c4, c4, c4, c4}));
  }
}
