#include "kernels/cpu/conv2d_winograd.h"

#include <omp.h>

#include <algorithm>
#include <cstdint>

#include "kernels/cpu/activations.h"
#define MOPT_ISA_SUFFIX(name) name##_scalar
#include "kernels/cpu/conv2d_winograd_impl.h"
#undef MOPT_ISA_SUFFIX
#include "mopt/thread_pool.h"

namespace mopt::kernels::cpu {

namespace {

// G of F(4x4, 3x3): U = G g G^T.
constexpr double kG[6][3] = {{1.0 / 4, 0, 0},
                             {-1.0 / 6, -1.0 / 6, -1.0 / 6},
                             {-1.0 / 6, 1.0 / 6, -1.0 / 6},
                             {1.0 / 24, 1.0 / 12, 1.0 / 6},
                             {1.0 / 24, -1.0 / 12, 1.0 / 6},
                             {0, 0, 1}};

// The transformed input and the products of one block (36 x tiles x (Cin + Cout) floats) are
// sized to stay in L2 and the local L3 while its 36 GEMMs run.
constexpr size_t kBlockBytes = size_t(3) << 20;

size_t per_thread_floats(int64_t block, const reference::Conv2dParams& p) {
  return (36 * static_cast<size_t>(block) * (p.cin + p.cout) + 15) / 16 * 16;
}

}  // namespace

bool Conv2dWinograd::applies(const reference::Conv2dParams& p) {
  return p.kh == 3 && p.kw == 3 && p.stride_h == 1 && p.stride_w == 1 && p.dilation_h == 1 &&
         p.dilation_w == 1 && p.groups == 1 && p.cin >= 16 && p.cout >= 16;
}

Conv2dWinograd::Conv2dWinograd(const reference::Conv2dParams& p, const float* w, Isa isa)
    : p_(p),
      isa_(isa),
      g_(gemm_kernel(isa, p.cout)),
      zeros_(p.cin, 0.f),
      max_threads_(std::max(1, omp_get_max_threads())) {
  const int64_t cin = p.cin, cout = p.cout;
  std::vector<float> u(static_cast<size_t>(cout * cin));
  for (int xi = 0; xi < 36; ++xi) {
    const int a = xi / 6, b = xi % 6;
    for (int64_t co = 0; co < cout; ++co)
      for (int64_t ci = 0; ci < cin; ++ci) {
        double s = 0;
        for (int ky = 0; ky < 3; ++ky)
          for (int kx = 0; kx < 3; ++kx)
            s += kG[a][ky] * double(w[((co * 3 + ky) * 3 + kx) * cin + ci]) * kG[b][kx];
        u[co * cin + ci] = static_cast<float>(s);
      }
    packed_.push_back(pack_b(u.data(), cout, cin, cin, g_));
  }
  const int64_t fit = static_cast<int64_t>(kBlockBytes / (36 * sizeof(float) * (cin + cout)));
  block_ = std::max<int64_t>(g_.mr, fit / g_.mr * g_.mr);
}

size_t Conv2dWinograd::scratch_bytes() const {
  return per_thread_floats(block_, p_) * max_threads_ * sizeof(float);
}

void Conv2dWinograd::run(const reference::Conv2dParams& p, const float* x, const float* bias,
                         const float* residual, float* y, int num_threads, float* scratch) const {
  if (p.n <= 0) return;
  const auto input = MOPT_ISA_VARIANTS(detail::winograd_input).at(isa_);
  const auto output = MOPT_ISA_VARIANTS(detail::winograd_output).at(isa_);
  const int threads = std::max(1, std::min(num_threads, max_threads_));
  const int64_t tiles_h = (p.oh + 3) / 4, tiles_w = (p.ow + 3) / 4;
  const int64_t tiles = p.n * tiles_h * tiles_w;
  // Smaller blocks when there are too few tiles to give every thread one.
  const int64_t share = (tiles + threads - 1) / threads;
  const int64_t block =
      std::min(block_, std::max<int64_t>(g_.mr, (share + g_.mr - 1) / g_.mr * g_.mr));
  const int64_t blocks = (tiles + block - 1) / block;
  const size_t buf_floats = per_thread_floats(block_, p_);
  parallel_for_each_item(blocks, threads, [&](int64_t bi, int thread) {
    float* v = scratch + buf_floats * thread;
    detail::WinogradBlock blk{&p,
                              x,
                              zeros_.data(),
                              bi * block,
                              std::min(block, tiles - bi * block),
                              tiles_w,
                              tiles_h * tiles_w,
                              v,
                              v + 36 * block * p.cin,
                              block};
    input(blk);
    for (int xi = 0; xi < 36; ++xi) {
      const PackedB& pb = packed_[xi];
      const float* a = blk.v + xi * block * p.cin;
      float* c = blk.m + xi * block * p.cout;
      for (int64_t pi = 0; pi < pb.num_panels(); ++pi) {
        const int pw = pb.panel_width(pi);
        const int nr = static_cast<int>(std::min<int64_t>(pb.nr, pb.n - pi * pb.nr));
        for (int64_t k0 = 0; k0 < p.cin; k0 += kKc) {
          const int64_t kc = std::min(kKc, p.cin - k0);
          for (int64_t r = 0; r < blk.count; r += g_.mr) {
            const int rows = static_cast<int>(std::min<int64_t>(g_.mr, blk.count - r));
            g_.ukernel(rows, nr, kc, a + r * p.cin + k0, p.cin, pb.panel(pi) + k0 * pw,
                       c + r * p.cout + pi * pb.nr, p.cout, k0 == 0, nullptr);
          }
        }
      }
    }
    output(blk, bias, y);
    if (p.act == Activation::None && !residual) return;
    for (int64_t i = 0; i < blk.count; ++i) {
      const int64_t t = blk.t0 + i, n = t / blk.tiles_per_image;
      const int64_t oy0 = (t % blk.tiles_per_image) / tiles_w * 4, ox0 = t % tiles_w * 4;
      const int64_t len = std::min<int64_t>(4, p.ow - ox0) * p.cout;
      for (int64_t oy = oy0; oy < std::min(p.oh, oy0 + 4); ++oy) {
        const int64_t offset = ((n * p.oh + oy) * p.ow + ox0) * p.cout;
        activate_inplace(isa_, y + offset, len, p.act, p.leaky_slope);
        if (residual)
          for (int64_t k = 0; k < len; ++k) y[offset + k] += residual[offset + k];
      }
    }
  });
}

}  // namespace mopt::kernels::cpu
