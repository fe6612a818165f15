#include "kernels/cpu/resize.h"

#include <cstring>

#define MOPT_ISA_SUFFIX(name) name##_scalar
#include "kernels/cpu/resize_impl.h"
#undef MOPT_ISA_SUFFIX
#include "mopt/thread_pool.h"

namespace mopt::kernels::cpu {

NearestTables make_nearest_tables(const ResizeParams& p) {
  NearestTables t;
  for (int64_t i = 0; i < p.out_h; ++i)
    t.src_y.push_back(reference::nearest_source_index(i, p.in_h, p.out_h));
  for (int64_t i = 0; i < p.out_w; ++i)
    t.src_x.push_back(reference::nearest_source_index(i, p.in_w, p.out_w));
  return t;
}

void resize_nearest(const ResizeParams& p, const NearestTables& t, const float* x, float* y,
                    int num_threads) {
  const int64_t C = p.channels, rows = p.n * p.out_h;
  const size_t pixel_bytes = static_cast<size_t>(C) * sizeof(float);
  parallel_for(rows, num_threads, [&](int64_t r) {
    int64_t n = r / p.out_h, oy = r % p.out_h;
    const float* in = x + (n * p.in_h + t.src_y[oy]) * p.in_w * C;
    float* out = y + r * p.out_w * C;
    for (int64_t ox = 0; ox < p.out_w; ++ox)
      std::memcpy(out + ox * C, in + t.src_x[ox] * C, pixel_bytes);
  });
}

BilinearTables make_bilinear_tables(const ResizeParams& p) {
  BilinearTables t;
  for (int64_t i = 0; i < p.out_h; ++i) {
    auto tap = reference::bilinear_tap(i, p.in_h, p.out_h);
    t.y0.push_back(tap.i0), t.y1.push_back(tap.i1), t.ly0.push_back(tap.l0),
        t.ly1.push_back(tap.l1);
  }
  for (int64_t i = 0; i < p.out_w; ++i) {
    auto tap = reference::bilinear_tap(i, p.in_w, p.out_w);
    t.x0.push_back(tap.i0), t.x1.push_back(tap.i1), t.lx0.push_back(tap.l0),
        t.lx1.push_back(tap.l1);
  }
  return t;
}

void resize_bilinear(Isa isa, const ResizeParams& p, const BilinearTables& t, const float* x,
                     float* y, int num_threads) {
  const detail::BilinearRowFn fn = MOPT_ISA_VARIANTS(detail::bilinear_row).at(isa);
  const int64_t rows = p.n * p.out_h;
  parallel_for(rows, num_threads, [&](int64_t r) { fn(p, t, x, y, r / p.out_h, r % p.out_h); });
}

}  // namespace mopt::kernels::cpu
