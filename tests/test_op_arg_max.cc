// ArgMax over the last axis (int32 [..., 1], the first maximum wins): hand-computed cases, fast vs
// reference, variable batch, infer's rejections.
#include <catch2/catch.hpp>
#include <cmath>

#include "op_test_util.h"

using namespace mopt;
using namespace mopt::test;

TEST_CASE("ArgMax on hand-computed values, ties go to the first maximum") {
  OpHarness h;
  h.input("x", {1, 2, 2, 3});
  h.node("a", ArgMaxAttrs{}, {0});
  CHECK(h.graph.tensors[h.graph.nodes.back().outputs[0]].dtype == DType::I32);
  const std::vector<float> x{0.f, 5.f, 1.f, 7.f, 7.f, 2.f, -3.f, -1.f, -1.f, -INFINITY, -2.f, 4.f};
  const auto configs = all_configs();
  for (const auto& config : configs) {
    auto out = h.run(config, {x});
    CHECK(out[0].shape == std::vector<int64_t>{1, 2, 2, 1});
    CHECK(out[0].i32 == std::vector<int32_t>{1, 0, 1, 2});
  }
}

TEST_CASE("ArgMax fast kernel matches the reference") {
  for (int64_t C : {1, 7, 16, 17, 40, 176}) {
    OpHarness h;
    h.input("x", {2, 5, 3, C});
    h.node("a", ArgMaxAttrs{}, {0});
    auto x = test::random_floats(2 * 5 * 3 * C, static_cast<uint32_t>(C));
    for (size_t i = 0; i < x.size(); i += 3) x[i] = std::round(x[i] * 2.f);  // plenty of ties
    auto want = h.run(kReference, {x});
    for (const KernelConfig& variant : fast_configs()) {
      INFO("C " << C);
      auto out = h.run(variant, {x}, {}, 2);
      CHECK(out[0].shape == std::vector<int64_t>{2, 5, 3, 1});
      CHECK(out[0].i32 == want[0].i32);
    }
  }
}

TEST_CASE("ArgMax on a variable batch: N = 0 and N = 2 of at most 3") {
  OpHarness h;
  h.input("x", {3, 4}, DType::F32, 0);
  h.node("a", ArgMaxAttrs{}, {0});
  CHECK(h.graph.tensors[h.graph.nodes.back().outputs[0]].variable_dim == 0);
  for (const auto& config : {kReference, fast(kernels::default_isa())}) {
    auto empty = h.run(config, {{}}, {{0, 4}});
    CHECK(empty[0].shape == std::vector<int64_t>{0, 1});
    auto two = h.run(config, {{1, 9, 3, 4, 0, 0, 0, 8}}, {{2, 4}});
    CHECK(two[0].shape == std::vector<int64_t>{2, 1});
    CHECK(two[0].i32 == std::vector<int32_t>{1, 3});
  }
}

TEST_CASE("ArgMax infer rejects bad inputs") {
  OpHarness h;
  int xi = h.input("xi", {2, 3}, DType::I32);
  int xv = h.input("xv", {5}, DType::F32, 0);
  int x = h.input("x", {2, 3});
  CHECK_THROWS_WITH(h.node("a", ArgMaxAttrs{}, {xi}), Catch::Contains("f32"));
  CHECK_THROWS_WITH(h.node("a", ArgMaxAttrs{}, {xv}), Catch::Contains("variable"));
  CHECK_THROWS_AS(h.node("a", ArgMaxAttrs{}, {x, x}), Error);
  CHECK_THROWS_AS(h.node("a", ArgMaxAttrs{}, {-1}), Error);
  auto outs = h.node("a", ArgMaxAttrs{}, {x}).outputs;
  CHECK(h.graph.tensors[outs[0]].shape == std::vector<int64_t>{2, 1});
}
