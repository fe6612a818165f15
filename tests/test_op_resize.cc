// ResizeNearest and ResizeBilinear: PyTorch's index/weight rules (expected values computed with
// PyTorch 1.13, F.interpolate(..., size=...), align_corners=False), fast vs reference, infer's
// rejections.
#include <catch2/catch.hpp>
#include <cmath>
#include <numeric>

#include "kernels/reference/resize.h"
#include "op_test_util.h"

using namespace mopt;
using namespace mopt::test;
namespace ref = mopt::kernels::reference;

namespace {

std::vector<int64_t> nearest_indices(int64_t in, int64_t out) {
  std::vector<int64_t> v;
  for (int64_t d = 0; d < out; ++d) v.push_back(ref::nearest_source_index(d, in, out));
  return v;
}

Attributes nearest_attrs(int h, int w) {
  return Attributes{std::in_place_index<static_cast<size_t>(OpType::ResizeNearest)>,
                    ResizeAttrs{h, w}};
}
Attributes bilinear_attrs(int h, int w) {
  return Attributes{std::in_place_index<static_cast<size_t>(OpType::ResizeBilinear)>,
                    ResizeAttrs{h, w}};
}

// PyTorch's effective weights, extracted from one-hot inputs: first source index and the weight of
// the next source pixel (0 where the next pixel is clamped to the same one).
void check_taps(int64_t in, int64_t out, const std::vector<int64_t>& i0,
                const std::vector<float>& l1) {
  REQUIRE(i0.size() == static_cast<size_t>(out));
  REQUIRE(l1.size() == static_cast<size_t>(out));
  for (int64_t d = 0; d < out; ++d) {
    auto t = ref::bilinear_tap(d, in, out);
    INFO(in << " -> " << out << ", dst " << d);
    CHECK(t.i0 == i0[d]);
    CHECK((t.i1 != t.i0 ? t.l1 : 0.f) == l1[d]);
    CHECK(t.l0 + t.l1 == 1.f);
  }
}

}  // namespace

TEST_CASE("ResizeNearest indices match PyTorch") {
  std::vector<int64_t> up39(78);
  for (int64_t d = 0; d < 78; ++d) up39[d] = d / 2;
  CHECK(nearest_indices(39, 78) == up39);
  std::vector<int64_t> down78(39);
  for (int64_t d = 0; d < 39; ++d) down78[d] = 2 * d;  // downsampling x2 keeps the even pixels
  CHECK(nearest_indices(78, 39) == down78);
  CHECK(nearest_indices(13, 40) ==
        std::vector<int64_t>{0, 0, 0, 0, 1, 1, 1, 2, 2, 2, 3, 3,  3,  4,  4,  4,  5,  5,  5,  6,
                             6, 6, 7, 7, 7, 8, 8, 8, 9, 9, 9, 10, 10, 10, 11, 11, 11, 12, 12, 12});
  CHECK(nearest_indices(40, 13) ==
        std::vector<int64_t>{0, 3, 6, 9, 12, 15, 18, 21, 24, 27, 30, 33, 36});
  CHECK(nearest_indices(5, 3) == std::vector<int64_t>{0, 1, 3});
}

TEST_CASE("ResizeNearest op picks the PyTorch pixels (reference and fast)") {
  // x[0, y, x, c] = 100 * y + x (+ 1000 c): every output names its source pixel.
  OpHarness h;
  h.input("x", {1, 5, 13, 2});
  h.node("up", nearest_attrs(3, 40), {0});
  std::vector<float> x;
  for (int y = 0; y < 5; ++y)
    for (int i = 0; i < 13; ++i)
      for (int c = 0; c < 2; ++c) x.push_back(100.f * y + i + 1000.f * c);
  const std::vector<int64_t> ys{0, 1, 3}, xs = nearest_indices(13, 40);
  std::vector<float> expected;
  for (int64_t y : ys)
    for (int64_t i : xs)
      for (int c = 0; c < 2; ++c) expected.push_back(100.f * y + i + 1000.f * c);
  const auto configs = all_configs();
  for (const auto& config : configs) {
    auto out = h.run(config, {x});
    CHECK(out[0].shape == std::vector<int64_t>{1, 3, 40, 2});
    CHECK(out[0].f32 == expected);
  }
}

TEST_CASE("ResizeBilinear indices and weights match PyTorch (float32 scale)") {
  check_taps(13, 40, {0, 0, 0, 0, 0, 1, 1, 1, 2, 2, 2, 3, 3,  3,  4,  4,  4,  5,  5,  5,
                      6, 6, 6, 7, 7, 7, 8, 8, 8, 9, 9, 9, 10, 10, 10, 11, 11, 11, 12, 12},
             {0.f,          0.f,          0.31249997f,   0.637499928f, 0.962499976f, 0.287499934f,
              0.612499952f, 0.937499881f, 0.262499899f,  0.587499857f, 0.912499905f, 0.237499863f,
              0.562499881f, 0.887499809f, 0.212499827f,  0.537499785f, 0.862499833f, 0.187499791f,
              0.512499809f, 0.837499738f, 0.162499756f,  0.487499744f, 0.812499762f, 0.13749972f,
              0.462499708f, 0.787499666f, 0.112499684f,  0.437499672f, 0.76249969f,  0.0874996483f,
              0.412499636f, 0.737499595f, 0.0624996126f, 0.387499601f, 0.712499619f, 0.0374995768f,
              0.362499565f, 0.687499523f, 0.f,           0.f});
  std::vector<int64_t> even(39);
  for (int d = 0; d < 39; ++d) even[d] = 2 * d;
  check_taps(78, 39, even, std::vector<float>(39, 0.5f));
  // 3.5 * (5/7 in float32) - 0.5 = 2.00000006: PyTorch's float arithmetic, not the exact 2.
  check_taps(5, 7, {0, 0, 1, 2, 2, 3, 4},
             {0.f, 0.571428597f, 0.285714328f, 5.96046448e-08f, 0.714285791f, 0.428571522f, 0.f});
  std::vector<int64_t> i0{0};
  std::vector<float> l1{0.f};
  for (int d = 1; d < 77; ++d) i0.push_back((d - 1) / 2), l1.push_back(d % 2 ? 0.25f : 0.75f);
  i0.push_back(38), l1.push_back(0.f);
  check_taps(39, 78, i0, l1);
}

TEST_CASE("ResizeBilinear 3x5 -> 4x7 matches PyTorch") {
  // x = arange(30) * 0.5 - 3 as NHWC [1, 3, 5, 2]; y = F.interpolate(x, (4, 7), 'bilinear') in
  // NHWC.
  std::vector<float> x(30);
  for (int i = 0; i < 30; ++i) x[i] = i * 0.5f - 3.f;
  const std::vector<float> expected{
      -3,          -2.5,         -2.42857146, -1.92857146, -1.71428561, -1.21428561, -0.99999994,
      -0.49999994, -0.285714209, 0.214285791, 0.428571522, 0.928571522, 1,           1.5,
      0.125,       0.625,        0.696428597, 1.19642854,  1.41071427,  1.91071427,  2.125,
      2.625,       2.83928585,   3.33928585,  3.55357146,  4.0535717,   4.125,       4.625,
      3.875,       4.375,        4.44642878,  4.94642878,  5.16071463,  5.66071463,  5.875,
      6.375,       6.58928585,   7.08928585,  7.3035717,   7.8035717,   7.875,       8.375,
      7,           7.5,          7.5714283,   8.0714283,   8.28571415,  8.78571415,  9,
      9.5,         9.71428585,   10.2142859,  10.4285717,  10.9285717,  11,          11.5};
  OpHarness h;
  h.input("x", {1, 3, 5, 2});
  h.node("bil", bilinear_attrs(4, 7), {0});
  const auto configs = all_configs();
  for (const auto& config : configs) {
    auto out = h.run(config, {x});
    CHECK(out[0].shape == std::vector<int64_t>{1, 4, 7, 2});
    expect_close(out[0].f32, expected, 1e-6, 1e-6);
  }
}

TEST_CASE("Resize fast kernels match the reference") {
  struct Sizes {
    int in_h, in_w, out_h, out_w;
  };
  const Sizes sizes[] = {{3, 5, 7, 9},     {13, 9, 40, 5}, {8, 8, 3, 5},
                         {39, 13, 78, 26}, {6, 10, 3, 5},  {1, 1, 3, 5},
                         {5, 4, 1, 1},     {7, 3, 7, 3}};  // 1x1 in, 1x1 out, same size
  int iter = 0;
  for (int64_t C : {1, 7, 16, 17, 40, 176})
    for (bool bilinear : {false, true}) {
      const Sizes& s = sizes[iter % 8];
      OpHarness h;
      h.input("x", {2, s.in_h, s.in_w, C});
      h.node("r", bilinear ? bilinear_attrs(s.out_h, s.out_w) : nearest_attrs(s.out_h, s.out_w),
             {0});
      auto x = test::random_floats(2 * s.in_h * s.in_w * C, iter, -5.f, 5.f);
      auto want = h.run(kReference, {x});
      for (const KernelConfig& variant : fast_configs()) {
        INFO("C " << C << " bilinear " << bilinear << " " << s.in_h << "x" << s.in_w << " -> "
                  << s.out_h << "x" << s.out_w << " kernel " << config_name(variant));
        auto out = h.run(variant, {x}, {}, 2);
        CHECK(out[0].shape == want[0].shape);
        if (bilinear)
          expect_close(out[0].f32, want[0].f32);
        else
          CHECK(out[0].f32 == want[0].f32);
      }
      ++iter;
    }
}

TEST_CASE("Resize on a variable batch: N = 0 and N = 3 of at most 4") {
  for (bool bilinear : {false, true}) {
    OpHarness h;
    h.input("x", {4, 5, 3, 17}, DType::F32, 0);
    h.node("r", bilinear ? bilinear_attrs(9, 7) : nearest_attrs(9, 7), {0});
    CHECK(h.graph.tensors[h.graph.nodes.back().outputs[0]].variable_dim == 0);
    for (int64_t n : {0, 3}) {
      auto x = test::random_floats(n * 5 * 3 * 17, 3);
      const auto want = test::check_fast_matches_reference(h, MOPT_CASE("N " << n), {x}, 1e-5, 1e-6,
                                                           {{n, 5, 3, 17}});
      REQUIRE(want[0].shape == std::vector<int64_t>{n, 9, 7, 17});
    }
  }
}

TEST_CASE("Resize infer rejects bad shapes and sizes") {
  OpHarness h;
  int x = h.input("x", {1, 4, 4, 3});
  int r3 = h.input("r3", {4, 4, 3});
  int xi = h.input("xi", {1, 4, 4, 3}, DType::I32);
  int xv = h.input("xv", {1, 4, 4, 3}, DType::F32, 1);
  CHECK_THROWS_WITH(h.node("r", bilinear_attrs(0, 4), {x}), Catch::Contains(">= 1"));
  CHECK_THROWS_WITH(h.node("r", nearest_attrs(4, -2), {x}), Catch::Contains(">= 1"));
  CHECK_THROWS_WITH(h.node("r", nearest_attrs(4, 4), {r3}), Catch::Contains("rank 4"));
  CHECK_THROWS_WITH(h.node("r", bilinear_attrs(4, 4), {xi}), Catch::Contains("f32"));
  CHECK_THROWS_WITH(h.node("r", bilinear_attrs(4, 4), {xv}), Catch::Contains("variable"));
  CHECK_THROWS_AS(h.node("r", bilinear_attrs(4, 4), {x, x}), Error);
  auto outs = h.node("r", bilinear_attrs(8, 2), {x}).outputs;
  CHECK(h.graph.tensors[outs[0]].shape == std::vector<int64_t>{1, 8, 2, 3});
}
