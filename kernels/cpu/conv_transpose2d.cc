#include "kernels/cpu/conv_transpose2d.h"

#include <omp.h>

#include <algorithm>
#include <stdexcept>
#include <vector>

#include "mopt/thread_pool.h"

namespace mopt::kernels::cpu {

namespace {
size_t per_thread_floats(int mr, int64_t cin) {
  return (static_cast<size_t>(mr) * std::min(cin, kKc) + 15) / 16 * 16;
}
// The one-tap path: row blocks of 8 micro-tiles share one B chunk, as in gemm(); a block's tile
// buffer is rows x (panel width rounded to 16 floats).
constexpr int kTilesPerBlock = 8;
int64_t one_tap_ldt(const PackedB& b) { return (b.panel_width(0) + 15) / 16 * 16; }
bool one_tap(const reference::ConvTranspose2dParams& p) {
  return p.kh == p.stride_h && p.kw == p.stride_w && p.pad_top == 0 && p.pad_left == 0 &&
         p.oh == p.h * p.stride_h && p.ow == p.w * p.stride_w;
}
// floor division for possibly negative a (b > 0)
int64_t floor_div(int64_t a, int64_t b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }
}  // namespace

ConvTranspose2dGemm::ConvTranspose2dGemm(const reference::ConvTranspose2dParams& p, const float* w,
                                         Isa isa)
    : p_(p), one_tap_(one_tap(p)), max_threads_(std::max(1, omp_get_max_threads())) {
  const int64_t taps = int64_t(p.kh) * p.kw;
  if (!one_tap_) {
    g_ = gemm_kernel(isa, p.cout);
    packed_ = pack_b(w, p.cout, taps * p.cin, taps * p.cin, g_);
    return;
  }
  // Column t * cout + co of B is w[co, tap t, :].
  std::vector<float> rows(static_cast<size_t>(taps * p.cout * p.cin));
  for (int64_t t = 0; t < taps; ++t)
    for (int64_t co = 0; co < p.cout; ++co)
      std::copy_n(w + (co * taps + t) * p.cin, p.cin, rows.data() + (t * p.cout + co) * p.cin);
  g_ = gemm_kernel(isa, taps * p.cout);
  packed_ = pack_b(rows.data(), taps * p.cout, p.cin, p.cin, g_);
}

size_t ConvTranspose2dGemm::scratch_bytes() const {
  if (one_tap_) {
    const size_t block = size_t(g_.mr) * kTilesPerBlock * one_tap_ldt(packed_);
    return (block * max_threads_ + packed_.n) * sizeof(float);
  }
  return per_thread_floats(g_.mr, p_.cin) * max_threads_ * sizeof(float);
}

void ConvTranspose2dGemm::run_one_tap(const reference::ConvTranspose2dParams& p, const float* x,
                                      const float* bias, float* y, int threads,
                                      float* scratch) const {
  const PackedB& b = packed_;
  const int64_t taps = int64_t(p.kh) * p.kw, m = p.n * p.h * p.w;
  float* bias_by_column = scratch;  // bias[co] repeated for each tap
  if (bias)
    for (int64_t t = 0; t < taps; ++t) std::copy_n(bias, p.cout, bias_by_column + t * p.cout);
  float* blocks = scratch + b.n;
  const int64_t ldt = one_tap_ldt(b), rows_per_block = int64_t(g_.mr) * kTilesPerBlock;
  const int64_t row_blocks = (m + rows_per_block - 1) / rows_per_block, panels = b.num_panels();
  parallel_for_each_item(row_blocks * panels, threads, [&](int64_t item, int thread) {
    const int64_t rb = item / panels, pi = item % panels;
    const int64_t r0 = rb * rows_per_block, r1 = std::min(m, r0 + rows_per_block);
    const int pw = b.panel_width(pi);
    const int nr = static_cast<int>(std::min<int64_t>(b.nr, b.n - pi * b.nr));
    const int64_t col0 = pi * b.nr;
    float* tile = blocks + thread * rows_per_block * ldt;
    for (int64_t k0 = 0; k0 < p.cin; k0 += kKc) {
      const int64_t kc = std::min(kKc, p.cin - k0);
      const bool first = k0 == 0, last = k0 + kc >= p.cin;
      for (int64_t r = r0; r < r1; r += g_.mr) {
        const int rows = static_cast<int>(std::min<int64_t>(g_.mr, r1 - r));
        Epilogue epi;
        epi.bias = bias ? bias_by_column + col0 : nullptr;
        epi.act = p.act;
        epi.slope = p.leaky_slope;
        g_.ukernel(rows, nr, kc, x + r * p.cin + k0, p.cin, b.panel(pi) + k0 * pw,
                   tile + (r - r0) * ldt, ldt, first, last ? &epi : nullptr);
      }
    }
    // Input pixel (img, iy, ix) and column t * cout + co go to output pixel
    // (img, iy * kh + t / kw, ix * kw + t % kw), channel co.
    for (int64_t r = r0; r < r1; ++r) {
      const int64_t img = r / (p.h * p.w), iy = (r / p.w) % p.h, ix = r % p.w;
      for (int64_t j = col0; j < col0 + nr;) {
        const int64_t t = j / p.cout, co = j % p.cout;
        const int64_t len = std::min(col0 + nr, (t + 1) * p.cout) - j;
        const int64_t oy = iy * p.kh + t / p.kw, ox = ix * p.kw + t % p.kw;
        std::copy_n(tile + (r - r0) * ldt + (j - col0), len,
                    y + ((img * p.oh + oy) * p.ow + ox) * p.cout + co);
        j += len;
      }
    }
  });
}

void ConvTranspose2dGemm::run(const reference::ConvTranspose2dParams& p, const float* x,
                              const float* bias, float* y, int num_threads, float* scratch) const {
  if (p.n <= 0) return;
  const int threads = std::max(1, std::min(num_threads, max_threads_));
  if (one_tap_) {
    if (!one_tap(p))
      throw std::logic_error("conv_transpose2d: run shape differs from the packed one");
    return run_one_tap(p, x, bias, y, threads, scratch);
  }
  const int mr = g_.mr;
  const int64_t sh = p.stride_h, sw = p.stride_w;
  const int64_t items = p.n * p.oh * sw;
  const size_t buf_floats = per_thread_floats(mr, p.cin);
  const PackedB& pb = packed_;
  parallel_for_each_item(items, threads, [&](int64_t item, int thread) {
    float* buf = scratch + buf_floats * thread;
    const int64_t n = item / (p.oh * sw), oy = (item / sw) % p.oh, q = item % sw;
    if (q >= p.ow) return;
    const int64_t count = (p.ow - q + sw - 1) / sw;  // output pixels ox = q + j*sw of this phase
    float* yrow = y + (n * p.oh + oy) * p.ow * p.cout;
    for (int64_t pi = 0; pi < pb.num_panels(); ++pi) {
      const int pw = pb.panel_width(pi);
      const int nr = static_cast<int>(std::min<int64_t>(pb.nr, pb.n - pi * pb.nr));
      const int64_t col0 = pi * pb.nr;
      for (int64_t j0 = 0; j0 < count; j0 += mr) {
        const int rows = static_cast<int>(std::min<int64_t>(mr, count - j0));
        const int64_t ox0 = q + j0 * sw;
        Epilogue epi;
        epi.bias = bias ? bias + col0 : nullptr;
        epi.act = p.act;
        epi.slope = p.leaky_slope;
        float* c = yrow + ox0 * p.cout + col0;
        const int64_t ldc = sw * p.cout;
        // Tap (ky, kx) reaches this tile when oy + pad_top - ky and ox0 + pad_left - kx are stride
        // multiples; the tile's rows then read input pixels ix0 .. ix0 + rows - 1.
        auto source = [&](int tap, int64_t* iy, int64_t* ix0) {
          const int ky = tap / p.kw, kx = tap % p.kw;
          const int64_t ty = oy + p.pad_top - ky, tx = ox0 + p.pad_left - kx;
          if (((ty % sh) + sh) % sh != 0 || ((tx % sw) + sw) % sw != 0) return false;
          *iy = floor_div(ty, sh);
          *ix0 = floor_div(tx, sw);
          return *iy >= 0 && *iy < p.h && *ix0 + rows - 1 >= 0 && *ix0 < p.w;
        };
        const int num_taps = p.kh * p.kw;
        int first_tap = -1, last_tap = -1;
        for (int tap = 0; tap < num_taps; ++tap) {
          int64_t iy, ix0;
          if (source(tap, &iy, &ix0)) {
            if (first_tap < 0) first_tap = tap;
            last_tap = tap;
          }
        }
        if (first_tap < 0) {
          g_.ukernel(rows, nr, 0, buf, 0, pb.panel(pi), c, ldc, true, &epi);
          continue;
        }
        for (int tap = first_tap; tap <= last_tap; ++tap) {
          int64_t iy, ix0;
          if (!source(tap, &iy, &ix0)) continue;
          const bool inside = ix0 >= 0 && ix0 + rows - 1 < p.w;
          const float* xrow = x + (n * p.h + iy) * p.w * p.cin;
          for (int64_t k0 = 0; k0 < p.cin; k0 += kKc) {
            const int64_t kc = std::min(kKc, p.cin - k0);
            const float* a;
            int64_t lda;
            if (inside) {
              a = xrow + ix0 * p.cin + k0;
              lda = p.cin;
            } else {
              gather_rows(xrow, ix0, 1, rows, p.w, p.cin, k0, kc, buf);
              a = buf;
              lda = kc;
            }
            const bool first = tap == first_tap && k0 == 0;
            const bool last = tap == last_tap && k0 + kc >= p.cin;
            const float* b = pb.panel(pi) + (int64_t(tap) * p.cin + k0) * pw;
            g_.ukernel(rows, nr, kc, a, lda, b, c, ldc, first, last ? &epi : nullptr);
          }
        }
      }
    }
  });
}

}  // namespace mopt::kernels::cpu
