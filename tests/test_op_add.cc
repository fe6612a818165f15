// Add with a fused activation: hand-computed cases, fast vs reference on every ISA, infer's
// rejections.
#include <catch2/catch.hpp>
#include <cmath>

#include "op_test_util.h"

using namespace mopt;
using namespace mopt::test;

TEST_CASE("Add reference and fast on hand-computed values") {
  for (auto kind :
       {Activation::None, Activation::Relu, Activation::LeakyRelu, Activation::Sigmoid}) {
    OpHarness h;
    h.input("a", {1, 1, 2, 2});
    h.input("b", {1, 1, 2, 2});
    AddAttrs attrs;
    attrs.act.kind = kind;
    attrs.act.leaky_slope = 0.5f;
    h.node("add", attrs, {0, 1});
    std::vector<float> want;
    switch (kind) {
      case Activation::None:
        want = {-3.f, 0.f, 2.f, 7.f};
        break;
      case Activation::Relu:
        want = {0.f, 0.f, 2.f, 7.f};
        break;
      case Activation::LeakyRelu:
        want = {-1.5f, 0.f, 2.f, 7.f};
        break;
      // sigmoid(-3) = 0.047425873, sigmoid(2) = 0.880797078, sigmoid(7) = 0.999088949
      case Activation::Sigmoid:
        want = {0.047425873f, 0.5f, 0.880797078f, 0.999088949f};
        break;
    }
    const auto configs = all_configs();
    for (const auto& config : configs) {
      auto out = h.run(config, {{-1.f, 2.f, 0.5f, 3.f}, {-2.f, -2.f, 1.5f, 4.f}});
      expect_close(out[0].f32, want, 1e-6, 1e-7);
    }
  }
}

TEST_CASE("Add fast kernels match the reference") {
  int iter = 0;
  for (int64_t C : {1, 7, 16, 17, 40, 176})
    for (auto kind :
         {Activation::None, Activation::Relu, Activation::LeakyRelu, Activation::Sigmoid}) {
      OpHarness h;
      h.input("a", {2, 3, 5, C});
      h.input("b", {2, 3, 5, C});
      AddAttrs attrs;
      attrs.act.kind = kind;
      h.node("add", attrs, {0, 1});
      const int64_t n = 2 * 3 * 5 * C;
      auto a = test::random_floats(n, iter, -3.f, 3.f),
           b = test::random_floats(n, iter + 50, -3.f, 3.f);
      test::check_fast_matches_reference(h, MOPT_CASE("C " << C << " act " << int(kind)), {a, b});
      ++iter;
    }
  CHECK(op_def(OpType::Add).inplace_input == 0);
}

TEST_CASE("Add on a variable batch: N = 0 and N = 4 of at most 6") {
  OpHarness h;
  h.input("a", {6, 17}, DType::F32, 0);
  h.input("b", {6, 17}, DType::F32, 0);
  h.node("add", AddAttrs{}, {0, 1});
  CHECK(h.graph.tensors[h.graph.nodes.back().outputs[0]].variable_dim == 0);
  for (int64_t n : {0, 4}) {
    auto a = test::random_floats(n * 17, 1), b = test::random_floats(n * 17, 2);
    const auto want = test::check_fast_matches_reference(h, MOPT_CASE("N " << n), {a, b}, 1e-5,
                                                         1e-6, {{n, 17}, {n, 17}});
    REQUIRE(want[0].shape == std::vector<int64_t>{n, 17});
  }
}

TEST_CASE("Add infer rejects bad inputs") {
  OpHarness h;
  int a = h.input("a", {1, 4, 4, 8});
  int b = h.input("b", {1, 4, 4, 7});
  int bi = h.input("bi", {1, 4, 4, 8}, DType::I32);
  int bv = h.input("bv", {1, 4, 4, 8}, DType::F32, 0);
  CHECK_THROWS_WITH(h.node("add", AddAttrs{}, {a, b}), Catch::Contains("broadcasting"));
  CHECK_THROWS_WITH(h.node("add", AddAttrs{}, {a, bi}), Catch::Contains("f32"));
  CHECK_THROWS_WITH(h.node("add", AddAttrs{}, {a, bv}), Catch::Contains("variable"));
  CHECK_THROWS_WITH(h.node("add", AddAttrs{}, {a}), Catch::Contains("2 inputs"));
  CHECK_THROWS_AS(h.node("add", AddAttrs{}, {a, -1}), Error);
  AddAttrs bad;
  bad.act.kind = static_cast<Activation>(7);
  CHECK_THROWS_WITH(h.node("add", bad, {a, a}), Catch::Contains("activation"));
  CHECK_NOTHROW(h.node("add", AddAttrs{}, {a, a}));
}
