// Conv2d: the reference kernel on hand-computed cases, every fast kernel (GEMM, depthwise, grouped)
// against the reference on random shapes for every supported ISA, and infer's rejections.
#include <catch2/catch.hpp>

#include "kernels/reference/conv2d.h"
#include "op_test_util.h"

using namespace mopt;
using namespace mopt::test;

namespace {

Conv2dAttrs attrs(int sh, int sw, int dh, int dw, Padding pad, int groups = 1,
                  Activation act = Activation::None, float slope = 0.01f) {
  Conv2dAttrs a;
  a.stride_h = sh;
  a.stride_w = sw;
  a.dilation_h = dh;
  a.dilation_w = dw;
  a.pad = pad;
  a.groups = groups;
  a.act.kind = act;
  a.act.leaky_slope = slope;
  return a;
}

std::vector<float> iota(size_t n, float start = 1.f) {
  std::vector<float> v(n);
  for (size_t i = 0; i < n; ++i) v[i] = start + float(i);
  return v;
}

struct Case {
  int64_t n, h, w, cin, cout;
  int kh, kw;
  Conv2dAttrs a;
  bool bias = true, residual = false, variable = false;
  int64_t actual_n = -1;  // run-time batch for a variable batch
};

// Runs the case with the reference and with the fast kernel at every ISA; returns the worst
// relative error.
double worst_error(const Case& c, uint32_t seed,
                   const std::vector<KernelConfig>& configs = fast_configs()) {
  OpHarness h;
  const int64_t cin_g = c.cin / c.a.groups;
  int x = h.input("x", {c.n, c.h, c.w, c.cin}, DType::F32, c.variable ? 0 : -1);
  int w = h.constant("w", {c.cout, c.kh, c.kw, cin_g},
                     test::random_floats(size_t(c.cout * c.kh * c.kw * cin_g), seed + 1));
  int b = c.bias ? h.constant("b", {c.cout}, test::random_floats(size_t(c.cout), seed + 2)) : -1;
  // The residual's shape is the output's: infer it first without the residual.
  std::vector<int64_t> out_shape;
  {
    OpHarness probe;
    int px = probe.input("x", {c.n, c.h, c.w, c.cin});
    int pw = probe.constant("w", {c.cout, c.kh, c.kw, cin_g},
                            std::vector<float>(size_t(c.cout * c.kh * c.kw * cin_g)));
    probe.node("probe", c.a, {px, pw});
    out_shape = probe.graph.tensors[probe.graph.nodes.back().outputs[0]].shape;
  }
  int r = c.residual ? h.input("r", out_shape, DType::F32, c.variable ? 0 : -1) : -1;
  std::vector<int> inputs{x, w, b};
  if (c.residual) inputs.push_back(r);
  h.node("conv", c.a, inputs);
  const int64_t n = c.actual_n >= 0 ? c.actual_n : c.n;
  std::vector<std::vector<float>> data{
      test::random_floats(size_t(n * c.h * c.w * c.cin), seed + 3)};
  std::vector<std::vector<int64_t>> shapes{{n, c.h, c.w, c.cin}};
  if (c.residual) {
    auto rs = out_shape;
    rs[0] = n;
    data.push_back(test::random_floats(size_t(test::count_of(rs)), seed + 4));
    shapes.push_back(rs);
  }
  if (!c.variable) shapes.clear();
  std::vector<OpHarness::Output> ref;
  const double worst = worst_fast_rel_diff(h, data, shapes, &ref, configs);
  REQUIRE(ref[0].shape[0] == n);
  return worst;
}

}  // namespace

TEST_CASE("conv2d reference: 3x3 box filter with padding, bias and relu") {
  kernels::reference::Conv2dParams p;
  p.h = p.w = 3;
  p.oh = p.ow = 3;
  p.kh = p.kw = 3;
  p.pad_top = p.pad_left = 1;
  p.act = Activation::Relu;
  std::vector<float> x = iota(9);  // 1..9
  std::vector<float> w(9, 1.f), bias{-13.f}, y(9);
  kernels::reference::conv2d(p, x.data(), w.data(), bias.data(), nullptr, y.data());
  // Neighbourhood sums 12 21 16 / 27 45 33 / 24 39 28, minus 13, relu.
  CHECK(y == std::vector<float>{0, 8, 3, 14, 32, 20, 11, 26, 15});
}

TEST_CASE(
    "conv2d reference: stride, dilation, asymmetric padding, groups, residual after leaky relu") {
  kernels::reference::Conv2dParams p;
  p.h = 4;
  p.w = 5;
  p.cin = 2;
  p.cout = 2;
  p.groups = 2;
  p.kh = 2;
  p.kw = 2;
  p.stride_h = 2;
  p.stride_w = 2;
  p.dilation_h = 1;
  p.dilation_w = 2;
  p.pad_top = 0;
  p.pad_left = 1;
  // OH = (4 + 0 + 0 - 2)/2 + 1 = 2, OW = (5 + 1 + 0 - 3)/2 + 1 = 2
  p.oh = 2;
  p.ow = 2;
  p.act = Activation::LeakyRelu;
  p.leaky_slope = 0.5f;
  // channel 0 = x, channel 1 = -x with x[y][x] = 10*y + x
  std::vector<float> x(4 * 5 * 2);
  for (int yy = 0; yy < 4; ++yy)
    for (int xx = 0; xx < 5; ++xx) {
      x[(yy * 5 + xx) * 2] = float(10 * yy + xx);
      x[(yy * 5 + xx) * 2 + 1] = -float(10 * yy + xx);
    }
  // group 0 weight [[1, 2], [3, 4]], group 1 weight all ones
  std::vector<float> w{1, 2, 3, 4, 1, 1, 1, 1};
  std::vector<float> residual{100, 200, 300, 400, 500, 600, 700, 800}, y(8);
  kernels::reference::conv2d(p, x.data(), w.data(), nullptr, residual.data(), y.data());
  // out (oy, ox): taps iy = 2oy + ky, ix = 2ox + 2kx - 1; then + residual.
  // (0,0): ix in {-1, 1}: ch0 = 2*x[0][1] + 4*x[1][1] = 2 + 44 = 46; ch1 = -(1 + 11) = -12 -> -6.
  // (0,1): ix in {1, 3}: ch0 = 1*1 + 2*3 + 3*11 + 4*13 = 92; ch1 = -(1+3+11+13) = -28 -> -14.
  // (1,0): iy in {2,3}: ch0 = 2*21 + 4*31 = 166; ch1 = -(21 + 31) -> -26.
  // (1,1): ch0 = 21 + 2*23 + 3*31 + 4*33 = 292; ch1 = -(21+23+31+33) = -108 -> -54.
  CHECK(y == std::vector<float>{146, 194, 392, 386, 666, 574, 992, 746});
}

TEST_CASE("conv2d fast kernels match the reference: 1x1 and dense k x k") {
  Padding none{0, 0, 0, 0}, same1{1, 1, 1, 1}, asym{0, 1, 1, 0};
  std::vector<Case> cases{
      {1, 7, 9, 16, 17, 1, 1, attrs(1, 1, 1, 1, none)},
      {1, 5, 13, 40, 7, 1, 1, attrs(1, 1, 1, 1, none, 1, Activation::LeakyRelu)},
      {2, 5, 7, 7, 40, 1, 1, attrs(2, 2, 1, 1, none, 1, Activation::Relu), false, true},
      {1, 9, 11, 17, 16, 3, 3, attrs(1, 1, 1, 1, same1, 1, Activation::Relu), true, true},
      {1, 9, 11, 16, 33, 3, 3, attrs(2, 2, 1, 1, asym)},
      {2, 13, 15, 7, 40, 3, 3, attrs(1, 1, 2, 3, Padding{2, 3, 2, 3}, 1, Activation::Sigmoid)},
      {1, 11, 9, 3, 48, 3, 3, attrs(2, 2, 1, 1, Padding{0, 0, 1, 1}, 1, Activation::LeakyRelu)},
      {1, 7, 7, 176, 17, 5, 5, attrs(1, 2, 1, 1, Padding{2, 2, 2, 2})},
      {1, 5, 7, 600, 40, 1, 1, attrs(1, 1, 1, 1, none)},  // K split into chunks
      {1, 3, 29, 40, 240, 1, 1, attrs(1, 1, 1, 1, none, 1, Activation::Relu), true,
       true},                                             // 48-wide panels
      {1, 3, 13, 24, 64, 1, 1, attrs(1, 1, 1, 1, none)},  // one 64-wide panel
      {1, 3, 3, 16, 16, 3, 3,
       attrs(1, 1, 4, 4, Padding{4, 4, 4, 4})},  // taps landing only on padding
      // 1x1 stride 1 over a batch runs as one GEMM over every pixel: tiles across rows and images
      {3, 14, 14, 64, 48, 1, 1, attrs(1, 1, 1, 1, none, 1, Activation::Relu), true, true},
      {2, 3, 5, 48, 40, 1, 1, attrs(1, 1, 1, 1, none, 2), true, true},  // groups
      {1, 7, 3, 33, 17, 1, 1, attrs(1, 1, 1, 1, none, 1, Activation::Sigmoid), false, true},
      // The stems (3 or 5 input channels): taps gathered into one K run per tile
      {2, 9, 37, 5, 48, 3, 3, attrs(2, 2, 1, 1, Padding{0, 0, 1, 1}, 1, Activation::LeakyRelu),
       true, true},
      {1, 8, 29, 3, 40, 3, 3, attrs(1, 1, 1, 1, Padding{1, 1, 1, 1}), true, false},
  };
  uint32_t seed = 10;
  for (const auto& c : cases) {
    INFO("case " << seed);
    CHECK(worst_error(c, seed) <= 2e-5);
    seed += 10;
  }
}

// Stride-1 3x3 dense convs run by Winograd F(4x4, 3x3) unless LoadOptions::winograd is off: tile
// tails (oh, ow not multiples of 4), asymmetric padding, channel tails, K > kKc, fused activations,
// residuals and batches, against the reference, with Winograd on and off at every ISA. The bound:
// the transforms scale values by up to 100 before the sums, so Winograd rounds 20-50x worse than
// the direct kernel; measured worst here (inputs and weights uniform in [-1, 1]) 1.2e-5 of max |y|
// at Cin 256 (the direct kernel: 4.4e-7), checked at 3e-5.
TEST_CASE("conv2d fast kernels match the reference: Winograd F(4x4, 3x3) and the direct kernel") {
  std::vector<KernelConfig> configs;
  for (KernelConfig c : fast_configs()) {
    configs.push_back(c);
    c.winograd = false;
    configs.push_back(c);
  }
  std::vector<Case> cases{
      {1, 4, 4, 16, 16, 3, 3, attrs(1, 1, 1, 1, Padding{1, 1, 1, 1})},
      {1, 1, 1, 16, 16, 3, 3, attrs(1, 1, 1, 1, Padding{1, 1, 1, 1})},  // one pixel, all padding
      {1, 13, 11, 17, 23, 3, 3, attrs(1, 1, 1, 1, Padding{1, 1, 1, 1}, 1, Activation::Relu)},
      {2, 9, 14, 33, 40, 3, 3, attrs(1, 1, 1, 1, Padding{0, 1, 2, 1}, 1, Activation::LeakyRelu),
       true, true},
      {1, 7, 10, 24, 64, 3, 3, attrs(1, 1, 1, 1, Padding{0, 0, 0, 0}), false},  // valid conv
      {1, 6, 5, 16, 17, 3, 3, attrs(1, 1, 1, 1, Padding{2, 0, 0, 2}, 1, Activation::Sigmoid)},
      {3, 14, 14, 64, 48, 3, 3, attrs(1, 1, 1, 1, Padding{1, 1, 1, 1}, 1, Activation::Relu), true,
       true},  // the mask head's shape: a batch of 14x14 RoIs
      {1, 5, 9, 600, 24, 3, 3, attrs(1, 1, 1, 1, Padding{1, 1, 1, 1})},  // K split into chunks
      {1, 9, 31, 256, 256, 3, 3, attrs(1, 1, 1, 1, Padding{1, 1, 1, 1}, 1, Activation::Relu)},
  };
  uint32_t seed = 900;
  for (const auto& c : cases) {
    INFO("case " << seed << ": " << c.n << "x" << c.h << "x" << c.w << "x" << c.cin << " -> "
                 << c.cout);
    const double worst = worst_error(c, seed, configs);
    CHECK(worst <= 3e-5);
    seed += 10;
  }
  for (int64_t n : {0, 1, 3}) {  // variable batch
    Case c{4, 6, 9, 16, 32, 3, 3, attrs(1, 1, 1, 1, Padding{1, 1, 1, 1}), true, true, true, n};
    INFO("variable batch n = " << n);
    CHECK(worst_error(c, 990 + uint32_t(n), configs) <= 3e-5);
  }
  for (int64_t n : {0, 1, 3}) {  // variable batch, 1x1 (flattened over the batch)
    Case c{4, 5, 3, 16, 17, 1, 1, attrs(1, 1, 1, 1, Padding{0, 0, 0, 0}), true, true, true, n};
    INFO("variable batch 1x1 n = " << n);
    CHECK(worst_error(c, 995 + uint32_t(n), configs) <= 2e-5);
  }
}

TEST_CASE("conv2d fast kernels match the reference: row-pair kernels for 8, 24 and 40 channels") {
  // AVX-512 computes two output pixels per vector pass for these widths: odd row counts leave a
  // lone last row, K tails and K > 128 cross the packing rounds, groups make ldc != cout.
  Padding none{0, 0, 0, 0}, same1{1, 1, 1, 1};
  std::vector<Case> cases{
      {1, 5, 13, 37, 40, 1, 1, attrs(1, 1, 1, 1, none, 1, Activation::LeakyRelu), true, true},
      {1, 3, 29, 240, 40, 1, 1, attrs(1, 1, 1, 1, none, 1, Activation::Relu), true, true},
      {1, 7, 9, 150, 24, 1, 1, attrs(1, 1, 1, 1, none, 1, Activation::Sigmoid), true, true},
      {1, 4, 11, 600, 8, 1, 1, attrs(1, 1, 1, 1, none), true},
      {2, 5, 7, 7, 24, 1, 1, attrs(2, 2, 1, 1, none, 1, Activation::Relu), false, true},
      {1, 9, 11, 17, 40, 3, 3, attrs(1, 1, 1, 1, same1, 1, Activation::Relu), true, true},
      {1, 7, 9, 48, 80, 3, 3, attrs(1, 1, 1, 1, same1, 2), true, true},  // 40 per group
      {1, 6, 5, 16, 48, 1, 1, attrs(1, 1, 1, 1, none, 2, Activation::LeakyRelu), true},
      {1, 1, 1, 9, 40, 1, 1, attrs(1, 1, 1, 1, none), true, true},  // a single row
  };
  uint32_t seed = 500;
  for (const auto& c : cases) {
    INFO("case " << seed << " cout " << c.cout);
    CHECK(worst_error(c, seed) <= 2e-5);
    seed += 10;
  }
}

TEST_CASE("conv2d fast kernels match the reference: variable batch N = 0 and N > 1") {
  Padding same1{1, 1, 1, 1};
  for (int64_t n : {0, 1, 3}) {
    Case dense{4,    5,    7,    16, 40, 3, 3, attrs(1, 1, 1, 1, same1, 1, Activation::Relu),
               true, true, true, n};
    Case dw{4, 7, 7, 17, 17, 3, 3, attrs(1, 1, 1, 1, same1, 17), true, true, true, n};
    INFO("n = " << n);
    CHECK(worst_error(dense, 100 + uint32_t(n)) <= 2e-5);
    CHECK(worst_error(dw, 200 + uint32_t(n)) <= 2e-5);
  }
}

TEST_CASE(
    "conv2d fast kernels match the reference: depthwise 3x3 and 5x5, strides and DPC dilations") {
  std::vector<Case> cases;
  const int64_t channels[] = {1, 7, 16, 17, 40, 176};
  for (int64_t c : channels) {
    cases.push_back({1, 9, 11, c, c, 3, 3,
                     attrs(1, 1, 1, 1, Padding{1, 1, 1, 1}, int(c), Activation::LeakyRelu)});
    cases.push_back(
        {2, 11, 13, c, c, 5, 5, attrs(2, 2, 1, 1, Padding{1, 1, 2, 2}, int(c)), false, true});
    // 5x5 stride 1 (EfficientNet's stages 3, 5, 6): rows long enough for 8-pixel steps, and
    // asymmetric padding
    cases.push_back({1, 7, 29, c, c, 5, 5,
                     attrs(1, 1, 1, 1, Padding{2, 2, 2, 2}, int(c), Activation::Relu), true, true});
    cases.push_back({2, 6, 21, c, c, 5, 5, attrs(1, 1, 1, 1, Padding{1, 3, 3, 1}, int(c))});
  }
  // The DPC rates (row, col) = padding, on small maps where most pixels are borders.
  const int rates[][2] = {{1, 6}, {6, 21}, {18, 15}, {6, 3}};
  for (auto& r : rates)
    cases.push_back(
        {1, 13, 47, 40, 40, 3, 3,
         attrs(1, 1, r[0], r[1], Padding{r[0], r[1], r[0], r[1]}, 40, Activation::Relu)});
  // Vertical dilation walks the rows by phase (oy mod d): two images, rows not a multiple of d,
  // asymmetric padding, and an 8 MB input (next-row prefetch d rows down).
  cases.push_back(
      {2, 14, 19, 24, 24, 3, 3, attrs(1, 1, 4, 2, Padding{3, 2, 5, 1}, 24), true, true});
  cases.push_back({1, 67, 123, 256, 256, 3, 3, attrs(1, 1, 2, 2, Padding{2, 2, 2, 2}, 256)});
  cases.push_back({1, 9, 15, 17, 17, 3, 3, attrs(2, 2, 2, 3, Padding{0, 3, 2, 1}, 17)});
  cases.push_back(
      {1, 6, 8, 16, 16, 2, 4, attrs(1, 1, 1, 1, Padding{0, 1, 1, 2}, 16)});  // generic size
  // Inputs of 8 MB and more: the kernel also prefetches the next row's new input rows.
  cases.push_back(
      {1, 64, 130, 256, 256, 3, 3, attrs(1, 1, 1, 1, Padding{1, 1, 1, 1}, 256, Activation::Relu)});
  cases.push_back({1, 65, 129, 256, 256, 5, 5, attrs(2, 2, 1, 1, Padding{2, 2, 1, 2}, 256)});
  cases.push_back(
      {1, 48, 156, 384, 384, 5, 5, attrs(1, 1, 1, 1, Padding{2, 2, 2, 2}, 384, Activation::Relu)});
  // Channel counts that are multiples of 256 pad the packed weight rows: the DPC's (6, 21) at its
  // B5 size, and 512 channels with a residual.
  cases.push_back({1, 24, 78, 256, 256, 3, 3,
                   attrs(1, 1, 6, 21, Padding{6, 21, 6, 21}, 256, Activation::LeakyRelu)});
  cases.push_back({1, 5, 9, 512, 512, 3, 3, attrs(1, 1, 1, 1, Padding{1, 1, 1, 1}, 512), true});
  uint32_t seed = 1000;
  for (const auto& c : cases) {
    INFO("case " << seed << " C " << c.cin << " k " << c.kh);
    CHECK(worst_error(c, seed) <= 2e-5);
    seed += 10;
  }
}

TEST_CASE("conv2d fast kernels match the reference: grouped and channel-multiplier convs") {
  std::vector<Case> cases{
      {1, 7, 9, 16, 32, 3, 3, attrs(1, 1, 1, 1, Padding{1, 1, 1, 1}, 4)},
      {1, 7, 9, 40, 40, 3, 3, attrs(2, 2, 1, 1, Padding{1, 1, 1, 1}, 8, Activation::Relu), true,
       true},
      {1, 5, 5, 7, 14, 3, 3,
       attrs(1, 1, 1, 1, Padding{1, 1, 1, 1}, 7)},  // depthwise with multiplier 2
  };
  uint32_t seed = 2000;
  for (const auto& c : cases) CHECK(worst_error(c, seed += 10) <= 2e-5);
}

TEST_CASE("conv2d infer rejects bad shapes and attributes") {
  auto try_node = [](std::vector<int64_t> xs, std::vector<int64_t> ws, Conv2dAttrs a,
                     int bias_len = -1, bool weight_const = true) {
    OpHarness h;
    int x = h.input("x", xs);
    int w = weight_const ? h.constant("w", ws, std::vector<float>(size_t(test::count_of(ws))))
                         : h.input("w", ws);
    std::vector<int> in{x, w};
    if (bias_len >= 0)
      in.push_back(h.constant("b", {bias_len}, std::vector<float>(size_t(bias_len))));
    h.node("conv", a, in);
  };
  Padding same1{1, 1, 1, 1};
  Conv2dAttrs ok = attrs(1, 1, 1, 1, same1);
  CHECK_NOTHROW(try_node({1, 8, 8, 4}, {6, 3, 3, 4}, ok, 6));
  CHECK_THROWS_AS(try_node({1, 8, 8, 4}, {6, 3, 3, 4}, attrs(0, 1, 1, 1, same1)), Error);
  CHECK_THROWS_AS(try_node({1, 8, 8, 4}, {6, 3, 3, 4}, attrs(1, 1, 1, 0, same1)), Error);
  CHECK_THROWS_AS(try_node({1, 8, 8, 4}, {6, 3, 3, 4}, attrs(1, 1, 1, 1, Padding{-1, 0, 0, 0})),
                  Error);
  CHECK_THROWS_AS(try_node({1, 8, 8, 4}, {6, 3, 3, 3}, ok), Error);  // Cin mismatch
  CHECK_THROWS_AS(try_node({1, 8, 8, 4}, {6, 3, 3, 2}, attrs(1, 1, 1, 1, same1, 3)),
                  Error);  // groups
  CHECK_THROWS_AS(try_node({1, 8, 8, 4}, {6, 3, 3, 4}, attrs(1, 1, 1, 1, same1, 0)), Error);
  CHECK_THROWS_AS(try_node({1, 8, 8}, {6, 3, 3, 4}, ok), Error);  // rank
  CHECK_THROWS_AS(try_node({1, 2, 2, 4}, {6, 3, 3, 4}, attrs(1, 1, 1, 1, Padding{})),
                  Error);                                               // OH < 1
  CHECK_THROWS_AS(try_node({1, 8, 8, 4}, {6, 3, 3, 4}, ok, 5), Error);  // bias length
  CHECK_THROWS_AS(try_node({1, 8, 8, 4}, {6, 3, 3, 4}, ok, -1, false),
                  Error);  // weight not constant
  Conv2dAttrs bad_act = ok;
  bad_act.act.kind = static_cast<Activation>(9);
  CHECK_THROWS_AS(try_node({1, 8, 8, 4}, {6, 3, 3, 4}, bad_act), Error);
  try {
    try_node({1, 8, 8, 4}, {6, 3, 3, 3}, ok);
  } catch (const Error& e) {
    CHECK(std::string(e.what()).find("Cin/groups = 4") != std::string::npos);
  }
  // Residual of the wrong shape.
  OpHarness h;
  int x = h.input("x", {1, 8, 8, 4});
  int w = h.constant("w", {6, 3, 3, 4}, std::vector<float>(6 * 9 * 4));
  int r = h.input("r", {1, 8, 8, 5});
  CHECK_THROWS_AS(h.node("conv", ok, {x, w, -1, r}), Error);
}

TEST_CASE("conv2d flops count multiply-adds twice") {
  OpHarness h;
  int x = h.input("x", {2, 8, 10, 4});
  int w = h.constant("w", {6, 3, 3, 2}, std::vector<float>(6 * 9 * 2));
  const Node& n = h.node("conv", attrs(2, 2, 1, 1, Padding{1, 1, 1, 1}, 2), {x, w});
  // out [2, 4, 5, 6]: 240 outputs x 18 MACs x 2
  CHECK(op_def(OpType::Conv2d).flops(n, h.graph) == Approx(240.0 * 18 * 2));
}
