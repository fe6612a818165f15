// Fast ResizeNearest and ResizeBilinear (NHWC). Index and weight tables are built once (the output
// and input H, W are static) with the reference rules, so both kernels pick exactly the reference's
// source pixels and weights. Nearest is one portable file (row copies); bilinear's channel loop is
// one template (resize_impl.h) compiled portable, AVX2 (resize_avx2.cc) and AVX-512
// (resize_avx512.cc).
#pragma once

#include <cstdint>
#include <vector>

#include "kernels/isa.h"
#include "kernels/reference/resize.h"

namespace mopt::kernels::cpu {

using reference::ResizeParams;

struct NearestTables {
  std::vector<int64_t> src_y, src_x;  // out_h, out_w source indices
};
NearestTables make_nearest_tables(const ResizeParams& p);
// p.n is the actual batch.
void resize_nearest(const ResizeParams& p, const NearestTables& t, const float* x, float* y,
                    int num_threads);

struct BilinearTables {
  std::vector<int64_t> y0, y1, x0, x1;
  std::vector<float> ly0, ly1, lx0, lx1;
};
BilinearTables make_bilinear_tables(const ResizeParams& p);
void resize_bilinear(Isa isa, const ResizeParams& p, const BilinearTables& t, const float* x,
                     float* y, int num_threads);

namespace detail {
using BilinearRowFn = void (*)(const ResizeParams& p, const BilinearTables& t, const float* x,
                               float* y, int64_t n, int64_t oy);
MOPT_DECLARE_ISA_VARIANTS(void, bilinear_row,
                          (const ResizeParams& p, const BilinearTables& t, const float* x, float* y,
                           int64_t n, int64_t oy));
}  // namespace detail

}  // namespace mopt::kernels::cpu
