// Slice: hand-computed crops, fast vs reference on random boxes, variable batch, infer's
// rejections.
#include <catch2/catch.hpp>
#include <cmath>
#include <random>

#include "op_test_util.h"

using namespace mopt;
using namespace mopt::test;
using mopt::kernels::Isa;

TEST_CASE("Slice on hand-computed values") {
  OpHarness h;
  h.input("x", {1, 3, 4, 2});
  SliceAttrs a;
  a.begin = {0, 1, 1, 1};
  a.end = {1, 3, 3, 2};
  h.node("s", a, {0});
  std::vector<float> x(24);
  for (int i = 0; i < 24; ++i) x[i] = static_cast<float>(i);  // x[0, y, w, c] = 8y + 2w + c
  const auto configs = all_configs();
  for (const auto& config : configs) {
    auto out = h.run(config, {x});
    CHECK(out[0].shape == std::vector<int64_t>{1, 2, 2, 1});
    CHECK(out[0].f32 == std::vector<float>{11, 13, 19, 21});
  }
}

TEST_CASE("Slice crops semantic logits to the unpadded size (i32 too)") {
  OpHarness h;
  h.input("x", {1, 4, 6, 3}, DType::I32);
  SliceAttrs a;
  a.begin = {0, 0, 0, 0};
  a.end = {1, 3, 5, 3};
  h.node("s", a, {0});
  std::vector<float> x(72);
  for (int i = 0; i < 72; ++i) x[i] = static_cast<float>(i);
  std::vector<int32_t> want;
  for (int y = 0; y < 3; ++y)
    for (int w = 0; w < 5; ++w)
      for (int c = 0; c < 3; ++c) want.push_back((y * 6 + w) * 3 + c);
  for (const auto& config : {kReference, fast(Isa::Scalar)}) {
    auto out = h.run(config, {x});
    CHECK(out[0].shape == std::vector<int64_t>{1, 3, 5, 3});
    CHECK(out[0].i32 == want);
  }
}

TEST_CASE("Slice fast kernel matches the reference on random boxes") {
  std::mt19937 rng(11);
  for (int64_t C : {1, 7, 16, 17, 40, 176})
    for (int rep = 0; rep < 4; ++rep) {
      std::vector<int64_t> shape{3, 5, 7, C};
      SliceAttrs a;
      for (int64_t d : shape) {
        int64_t b = std::uniform_int_distribution<int64_t>(0, d - 1)(rng);
        int64_t e = std::uniform_int_distribution<int64_t>(b + 1, d)(rng);
        if (rep == 0) b = 0, e = d;  // whole tensor
        a.begin.push_back(b), a.end.push_back(e);
      }
      OpHarness h;
      h.input("x", shape);
      h.node("s", a, {0});
      auto x = test::random_floats(test::count_of(shape), rep);
      test::check_fast_matches_reference(h, MOPT_CASE("C " << C << " rep " << rep), {x}, 0, 0);
    }
}

TEST_CASE("Slice on a variable batch: N = 0 and N = 3 of at most 5") {
  OpHarness h;
  h.input("x", {5, 6}, DType::F32, 0);
  SliceAttrs a;
  a.begin = {0, 2};
  a.end = {5, 4};
  h.node("s", a, {0});
  CHECK(h.graph.tensors[h.graph.nodes.back().outputs[0]].variable_dim == 0);
  std::vector<float> x(18);
  for (int i = 0; i < 18; ++i) x[i] = static_cast<float>(i);
  for (const auto& config : {kReference, fast(Isa::Scalar)}) {
    auto empty = h.run(config, {{}}, {{0, 6}});
    CHECK(empty[0].shape == std::vector<int64_t>{0, 2});
    auto three = h.run(config, {x}, {{3, 6}});
    CHECK(three[0].shape == std::vector<int64_t>{3, 2});
    CHECK(three[0].f32 == std::vector<float>{2, 3, 8, 9, 14, 15});
  }
}

TEST_CASE("Slice infer rejects bad ranges") {
  OpHarness h;
  int x = h.input("x", {2, 4});
  int xv = h.input("xv", {5, 4}, DType::F32, 0);
  auto slice = [](std::vector<int64_t> b, std::vector<int64_t> e) {
    SliceAttrs a;
    a.begin = std::move(b);
    a.end = std::move(e);
    return a;
  };
  CHECK_THROWS_WITH(h.node("s", slice({0}, {2}), {x}), Catch::Contains("one value per dimension"));
  CHECK_THROWS_WITH(h.node("s", slice({0, 2}, {2, 2}), {x}), Catch::Contains("dimension 1"));
  CHECK_THROWS_WITH(h.node("s", slice({0, 0}, {3, 4}), {x}), Catch::Contains("dimension 0"));
  CHECK_THROWS_WITH(h.node("s", slice({-1, 0}, {2, 4}), {x}), Catch::Contains("dimension 0"));
  CHECK_THROWS_WITH(h.node("s", slice({1, 0}, {5, 4}), {xv}), Catch::Contains("sliced whole"));
  CHECK_THROWS_AS(h.node("s", slice({0, 0}, {2, 4}), {x, x}), Error);
  auto outs = h.node("s", slice({1, 1}, {2, 3}), {x}).outputs;
  CHECK(h.graph.tensors[outs[0]].shape == std::vector<int64_t>{1, 2});
}
