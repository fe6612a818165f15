// Concat along any axis: hand-computed cases, fast vs reference, variable batch, infer's
// rejections.
#include <catch2/catch.hpp>
#include <cmath>

#include "op_test_util.h"

using namespace mopt;
using namespace mopt::test;
using mopt::kernels::Isa;

TEST_CASE("Concat on hand-computed values, channels and axis 1") {
  const auto configs = all_configs();
  {
    OpHarness h;
    h.input("a", {1, 2, 1, 1});
    h.input("b", {1, 2, 1, 2});
    h.node("cat", ConcatAttrs{-1}, {0, 1});
    for (const auto& config : configs) {
      auto out = h.run(config, {{1.f, 2.f}, {10.f, 11.f, 20.f, 21.f}});
      CHECK(out[0].shape == std::vector<int64_t>{1, 2, 1, 3});
      CHECK(out[0].f32 == std::vector<float>{1.f, 10.f, 11.f, 2.f, 20.f, 21.f});
    }
  }
  {
    OpHarness h;
    h.input("a", {2, 1, 2});
    h.input("b", {2, 2, 2});
    h.node("cat", ConcatAttrs{1}, {0, 1});
    for (const auto& config : configs) {
      auto out = h.run(config, {{1.f, 2.f, 3.f, 4.f}, {5.f, 6.f, 7.f, 8.f, 9.f, 10.f, 11.f, 12.f}});
      CHECK(out[0].shape == std::vector<int64_t>{2, 3, 2});
      CHECK(out[0].f32 ==
            std::vector<float>{1.f, 2.f, 5.f, 6.f, 7.f, 8.f, 3.f, 4.f, 9.f, 10.f, 11.f, 12.f});
    }
  }
}

TEST_CASE("Concat of int32 tensors") {
  OpHarness h;
  h.input("a", {2, 1}, DType::I32);
  h.input("b", {2, 1}, DType::I32);
  h.node("cat", ConcatAttrs{0}, {0, 1});
  for (const auto& config : {kReference, fast(Isa::Scalar)}) {
    auto out = h.run(config, {{3.f, -4.f}, {5.f, 6.f}});
    CHECK(out[0].i32 == std::vector<int32_t>{3, -4, 5, 6});
  }
}

TEST_CASE("Concat fast kernel matches the reference on every axis") {
  int iter = 0;
  for (int64_t C : {1, 7, 16, 17, 40, 176})
    for (int axis : {-1, 0, 1, 2, 3}) {
      std::vector<int64_t> base{2, 5, 3, C};
      OpHarness h;
      std::vector<std::vector<float>> data;
      std::vector<int> ins;
      for (int k = 0; k < 3; ++k) {
        auto shape = base;
        shape[axis < 0 ? 3 : axis] += k;  // different extents along the axis
        ins.push_back(h.input("x" + std::to_string(k), shape));
        data.push_back(test::random_floats(test::count_of(shape), iter * 3 + k));
      }
      h.node("cat", ConcatAttrs{axis}, ins);
      auto want = h.run(kReference, data);
      for (const KernelConfig& variant : fast_configs()) {
        INFO("C " << C << " axis " << axis);
        auto out = h.run(variant, data, {}, 2);
        CHECK(out[0].shape == want[0].shape);
        CHECK(out[0].f32 == want[0].f32);
      }
      ++iter;
    }
}

TEST_CASE("Concat on a variable batch: N = 0 and N = 3 of at most 4") {
  OpHarness h;
  h.input("a", {4, 7}, DType::F32, 0);
  h.input("b", {4, 17}, DType::F32, 0);
  h.node("cat", ConcatAttrs{-1}, {0, 1});
  CHECK(h.graph.tensors[h.graph.nodes.back().outputs[0]].variable_dim == 0);
  for (int64_t n : {0, 3}) {
    auto a = test::random_floats(n * 7, 1), b = test::random_floats(n * 17, 2);
    auto want = h.run(kReference, {a, b}, {{n, 7}, {n, 17}});
    REQUIRE(want[0].shape == std::vector<int64_t>{n, 24});
    if (n == 3) CHECK(want[0].f32[7] == b[0]);
    for (const KernelConfig& variant : fast_configs()) {
      INFO("kernel " << config_name(variant));
      auto out = h.run(variant, {a, b}, {{n, 7}, {n, 17}});
      CHECK(out[0].shape == want[0].shape);
      CHECK(out[0].f32 == want[0].f32);
    }
  }
}

TEST_CASE("Concat infer rejects bad inputs and axes") {
  OpHarness h;
  int a = h.input("a", {1, 4, 4, 8});
  int b = h.input("b", {1, 4, 5, 8});
  int c = h.input("c", {1, 4, 4});
  int ai = h.input("ai", {1, 4, 4, 8}, DType::I32);
  int av = h.input("av", {4, 8}, DType::F32, 0);
  int aw = h.input("aw", {4, 8});
  CHECK_THROWS_WITH(h.node("cat", ConcatAttrs{-1}, {a, b}), Catch::Contains("incompatible"));
  CHECK_THROWS_WITH(h.node("cat", ConcatAttrs{-1}, {a, c}), Catch::Contains("incompatible"));
  CHECK_THROWS_WITH(h.node("cat", ConcatAttrs{4}, {a, a}), Catch::Contains("out of range"));
  CHECK_THROWS_WITH(h.node("cat", ConcatAttrs{-5}, {a, a}), Catch::Contains("out of range"));
  CHECK_THROWS_WITH(h.node("cat", ConcatAttrs{-1}, {a, ai}), Catch::Contains("dtype"));
  CHECK_THROWS_WITH(h.node("cat", ConcatAttrs{0}, {av, av}), Catch::Contains("variable"));
  CHECK_THROWS_WITH(h.node("cat", ConcatAttrs{1}, {av, aw}), Catch::Contains("variable"));
  CHECK_THROWS_AS(h.node("cat", ConcatAttrs{-1}, {}), Error);
  CHECK_THROWS_AS(h.node("cat", ConcatAttrs{-1}, {a, -1}), Error);
  auto outs = h.node("cat", ConcatAttrs{2}, {a, b}).outputs;
  CHECK(h.graph.tensors[outs[0]].shape == std::vector<int64_t>{1, 4, 9, 8});
}
