// ConvTranspose2d: the reference on hand-computed cases, the fast kernel against it for every ISA,
// and infer.
#include <catch2/catch.hpp>

#include "kernels/reference/conv_transpose2d.h"
#include "op_test_util.h"

using namespace mopt;
using namespace mopt::test;

namespace {

ConvTranspose2dAttrs attrs(int sh, int sw, Padding pad = {}, Activation act = Activation::None) {
  ConvTranspose2dAttrs a;
  a.stride_h = sh;
  a.stride_w = sw;
  a.pad = pad;
  a.act.kind = act;
  return a;
}

double worst_error(int64_t n, int64_t h, int64_t w, int64_t cin, int64_t cout, int kh, int kw,
                   const ConvTranspose2dAttrs& a, bool bias, uint32_t seed, bool variable = false,
                   int64_t actual_n = -1) {
  OpHarness hs;
  int x = hs.input("x", {n, h, w, cin}, DType::F32, variable ? 0 : -1);
  int wt = hs.constant("w", {cout, kh, kw, cin},
                       test::random_floats(size_t(cout * kh * kw * cin), seed));
  int b = bias ? hs.constant("b", {cout}, test::random_floats(size_t(cout), seed + 1)) : -1;
  hs.node("deconv", a, {x, wt, b});
  const int64_t rn = actual_n >= 0 ? actual_n : n;
  std::vector<std::vector<float>> data{test::random_floats(size_t(rn * h * w * cin), seed + 2)};
  std::vector<std::vector<int64_t>> shapes;
  if (variable) shapes.push_back({rn, h, w, cin});
  std::vector<OpHarness::Output> ref;
  const double worst = worst_fast_rel_diff(hs, data, shapes, &ref);
  REQUIRE(ref[0].shape[0] == rn);
  return worst;
}

}  // namespace

TEST_CASE("conv_transpose2d reference: 2x2 stride 2 places each tap") {
  kernels::reference::ConvTranspose2dParams p;
  p.h = 1;
  p.w = 2;
  p.oh = 2;
  p.ow = 4;
  std::vector<float> x{1, 10}, w{1, 2, 3, 4}, bias{0.5f}, y(8);
  kernels::reference::conv_transpose2d(p, x.data(), w.data(), bias.data(), y.data());
  CHECK(y == std::vector<float>{1.5f, 2.5f, 10.5f, 20.5f, 3.5f, 4.5f, 30.5f, 40.5f});
}

TEST_CASE("conv_transpose2d reference: overlapping 3x3 stride 2 with cropping and relu") {
  kernels::reference::ConvTranspose2dParams p;
  p.h = 1;
  p.w = 2;
  p.kh = p.kw = 3;
  p.pad_top = 1;
  p.pad_left = 1;
  // full 3 x 5, cropped by 1 on top/left/bottom/right -> 1 x 3
  p.oh = 1;
  p.ow = 3;
  p.act = Activation::Relu;
  std::vector<float> x{1, -2}, w{0, 0, 0, 1, 2, 3, 0, 0, 0}, y(3);
  kernels::reference::conv_transpose2d(p, x.data(), w.data(), nullptr, y.data());
  // full row 1: x0 at ox 0..2 (1,2,3), x1 at ox 2..4 (-2,-4,-6): [1, 2, 1, -4, -6]; crop ox 1..3 ->
  // [2, 1, -4]
  CHECK(y == std::vector<float>{2, 1, 0});
}

TEST_CASE("conv_transpose2d fast kernel matches the reference") {
  uint32_t seed = 1;
  for (int64_t c : {1, 7, 8, 16, 17, 24, 40}) {  // 8, 24, 40: row pairs, ldc = stride * cout
    INFO("C " << c);
    CHECK(worst_error(2, 7, 5, c, 33, 2, 2, attrs(2, 2), true, seed++) <= 2e-5);
    CHECK(worst_error(1, 5, 9, 17, c, 3, 3, attrs(2, 2, Padding{1, 1, 0, 1}, Activation::Relu),
                      c % 2, seed++) <= 2e-5);
  }
  CHECK(worst_error(1, 5, 9, 17, 40, 3, 3, attrs(2, 2, Padding{1, 1, 0, 1}, Activation::LeakyRelu),
                    true, seed++) <= 2e-5);
  CHECK(worst_error(1, 4, 6, 176, 16, 4, 4, attrs(2, 2, Padding{1, 1, 1, 1}), true, seed++) <=
        2e-5);
  CHECK(worst_error(1, 3, 5, 8, 9, 3, 2, attrs(3, 1, Padding{0, 1, 2, 0}, Activation::LeakyRelu),
                    true, seed++) <= 2e-5);
  CHECK(worst_error(1, 3, 3, 600, 16, 2, 2, attrs(2, 2), false, seed++) <= 2e-5);  // K chunks
  // Kernel = stride, no crop: one GEMM over taps * cout columns; panels that straddle two taps, the
  // paired layouts (taps * cout = 8, 24, 40), a 3x3 stride 3, a 1x1 stride 1, K chunks.
  for (int64_t cout : {1, 2, 5, 6, 10, 12, 13, 100}) {
    INFO("Cout " << cout);
    CHECK(worst_error(2, 3, 7, 19, cout, 2, 2, attrs(2, 2), cout % 2, seed++) <= 2e-5);
  }
  CHECK(worst_error(2, 5, 4, 33, 7, 3, 3, attrs(3, 3, {}, Activation::Relu), true, seed++) <= 2e-5);
  CHECK(worst_error(1, 6, 5, 24, 17, 3, 2, attrs(3, 2), true, seed++) <= 2e-5);
  CHECK(worst_error(3, 5, 5, 16, 24, 1, 1, attrs(1, 1, {}, Activation::LeakyRelu), true, seed++) <=
        2e-5);
  CHECK(worst_error(1, 9, 11, 1030, 20, 2, 2, attrs(2, 2), true, seed++) <= 2e-5);
  // The mask head: 256 -> 256 at 14x14 on a variable detection count.
  for (int64_t n : {0, 1, 3})
    CHECK(worst_error(4, 14, 14, 64, 64, 2, 2, attrs(2, 2, {}, Activation::Relu), true, 50, true,
                      n) <= 2e-5);
}

TEST_CASE("conv_transpose2d infer rejects bad inputs") {
  auto make = [](std::vector<int64_t> xs, std::vector<int64_t> ws, ConvTranspose2dAttrs a) {
    OpHarness h;
    int x = h.input("x", xs);
    int w = h.constant("w", ws, std::vector<float>(size_t(test::count_of(ws))));
    return h.node("d", a, {x, w}).outputs.size();
  };
  CHECK(make({1, 14, 14, 8}, {4, 2, 2, 8}, attrs(2, 2)) == 1);
  CHECK_THROWS_AS(make({1, 14, 14, 8}, {4, 2, 2, 7}, attrs(2, 2)), Error);
  CHECK_THROWS_AS(make({1, 14, 14, 8}, {4, 2, 2, 8}, attrs(0, 2)), Error);
  CHECK_THROWS_AS(make({1, 14, 14, 8}, {4, 2, 2, 8}, attrs(2, 2, Padding{-1, 0, 0, 0})), Error);
  CHECK_THROWS_AS(make({1, 1, 1, 8}, {4, 2, 2, 8}, attrs(2, 2, Padding{1, 0, 1, 0})),
                  Error);  // OH 0
  CHECK_THROWS_AS(make({1, 14, 8}, {4, 2, 2, 8}, attrs(2, 2)), Error);
  OpHarness h;
  int x = h.input("x", {1, 4, 4, 8});
  int w = h.constant("w", {4, 2, 2, 8}, std::vector<float>(128));
  const Node& n = h.node("d", attrs(2, 2), {x, w});
  CHECK(h.graph.tensors[n.outputs[0]].shape == std::vector<int64_t>{1, 8, 8, 4});
  CHECK(op_def(OpType::ConvTranspose2d).flops(n, h.graph) == Approx(2.0 * 16 * 8 * 4 * 4));
}
