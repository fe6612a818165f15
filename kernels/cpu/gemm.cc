#include "kernels/cpu/gemm.h"

#include <algorithm>
#include <cstring>

#include "kernels/reference/conv2d.h"
#include "mopt/thread_pool.h"

namespace mopt::kernels::cpu {

namespace {

// Portable micro-kernel: 4 rows x 16 columns; the inner loop over columns auto-vectorises at SSE2.
void ukernel_scalar(int mr, int nr, int64_t kc, const float* a, int64_t lda, const float* b,
                    float* c, int64_t ldc, bool first, const Epilogue* epi) {
  constexpr int kNr = 16;
  const int ldb = nr > 0 ? (nr + kNr - 1) / kNr * kNr : kNr;
  for (int r = 0; r < mr; ++r) {
    float acc[kNr] = {};
    for (int64_t k = 0; k < kc; ++k) {
      const float av = a[r * lda + k];
      const float* bk = b + k * ldb;
      for (int j = 0; j < kNr; ++j) acc[j] += av * bk[j];
    }
    float* cr = c + r * ldc;
    for (int j = 0; j < nr; ++j) {
      float x = acc[j];
      if (!first) x += cr[j];
      if (epi) {
        if (epi->bias) x += epi->bias[j];
        x = reference::activate(x, epi->act, epi->slope);
        if (epi->residual) x += epi->residual[r * epi->ldr + j];
      }
      cr[j] = x;
    }
  }
}

GemmKernel gemm_kernel_scalar(int64_t) { return {4, 16, 16, ukernel_scalar}; }

}  // namespace

GemmKernel gemm_kernel(Isa isa, int64_t n) {
  return IsaVariants<GemmKernel (*)(int64_t)>{gemm_kernel_scalar, gemm_kernel_avx2,
                                              gemm_kernel_avx512}
      .at(isa)(n);
}

PackedB pack_b(const float* w, int64_t n, int64_t k, int64_t ldw, const GemmKernel& g) {
  PackedB pb;
  pb.k = k;
  pb.n = n;
  pb.nr = g.nr;
  pb.nr_min = g.nr_min;
  pb.paired = g.paired;
  if (g.paired) {
    pb.nr = static_cast<int>(n);
    const int64_t width = n + 8, own = n - 8;  // own: columns with a vector per row
    pb.data.assign(static_cast<size_t>(std::max<int64_t>(width * k, 1)), 0.f);
    for (int64_t kk = 0; kk < k; ++kk) {
      float* dst = pb.data.data() + kk * width;
      for (int64_t j = 0; j < own; ++j) dst[j] = w[j * ldw + kk];
      for (int64_t j = 0; j < 8; ++j)
        dst[own + 2 * j] = dst[own + 2 * j + 1] = w[(own + j) * ldw + kk];
    }
    return pb;
  }
  const int64_t panels = pb.num_panels();
  int64_t total = 0;
  for (int64_t p = 0; p < panels; ++p) total += int64_t(pb.panel_width(p)) * k;
  pb.data.assign(static_cast<size_t>(std::max<int64_t>(total, 1)), 0.f);
  for (int64_t p = 0; p < panels; ++p) {
    const int pw = pb.panel_width(p);
    float* dst = pb.data.data() + p * g.nr * k;
    for (int j = 0; j < pw; ++j) {
      const int64_t col = p * g.nr + j;
      if (col >= n) break;
      for (int64_t kk = 0; kk < k; ++kk) dst[kk * pw + j] = w[col * ldw + kk];
    }
  }
  return pb;
}

void gather_rows(const float* xrow, int64_t ix0, int64_t step, int rows, int64_t w, int64_t cin,
                 int64_t k0, int64_t kc, float* buf) {
  for (int r = 0; r < rows; ++r) {
    const int64_t ix = ix0 + int64_t(r) * step;
    if (ix >= 0 && ix < w)
      std::memcpy(buf + r * kc, xrow + ix * cin + k0, kc * sizeof(float));
    else
      std::memset(buf + r * kc, 0, kc * sizeof(float));
  }
}

void gemm(const GemmKernel& g, int64_t m, const float* a, int64_t lda, const PackedB& b,
          const float* bias, const float* residual, int64_t ldr, float* c, int64_t ldc,
          Activation act, float slope, int num_threads) {
  const int64_t panels = b.num_panels();
  // Row blocks of 8 micro-tiles keep one B chunk hot across them; small M is split over panels too.
  const int64_t rows_per_block = int64_t(g.mr) * 8;
  const int64_t row_blocks = (m + rows_per_block - 1) / rows_per_block;
  const int64_t items = row_blocks * panels;
  parallel_for_each_item(items, num_threads, [&](int64_t item, int) {
    const int64_t rb = item / panels, p = item % panels;
    const int64_t r0 = rb * rows_per_block, r1 = std::min(m, r0 + rows_per_block);
    const int pw = b.panel_width(p);
    const int nr = static_cast<int>(std::min<int64_t>(b.nr, b.n - p * b.nr));
    const float* panel = b.panel(p);
    (void)pw;
    for (int64_t k0 = 0; k0 < b.k || k0 == 0; k0 += kKc) {
      const int64_t kc = std::min(kKc, b.k - k0);
      const bool first = k0 == 0, last = k0 + kc >= b.k;
      for (int64_t r = r0; r < r1; r += g.mr) {
        const int mr = static_cast<int>(std::min<int64_t>(g.mr, r1 - r));
        Epilogue epi;
        epi.bias = bias ? bias + p * b.nr : nullptr;
        epi.residual = residual ? residual + r * ldr + p * b.nr : nullptr;
        epi.ldr = ldr;
        epi.act = act;
        epi.slope = slope;
        g.ukernel(mr, nr, kc, a + r * lda + k0, lda, panel + k0 * pw, c + r * ldc + p * b.nr, ldc,
                  first, last ? &epi : nullptr);
      }
      if (b.k == 0) break;
    }
  });
}

}  // namespace mopt::kernels::cpu
