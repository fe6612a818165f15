#include "kernels/reference/resize.h"

#include <algorithm>
#include <cmath>

namespace mopt::kernels::reference {

int64_t nearest_source_index(int64_t dst, int64_t in_size, int64_t out_size) {
  // PyTorch special-cases these two; the general rule gives the same indices for them.
  if (out_size == in_size) return dst;
  if (out_size == 2 * in_size) return dst >> 1;
  float scale = static_cast<float>(in_size) / static_cast<float>(out_size);
  int64_t src = static_cast<int64_t>(std::floor(static_cast<float>(dst) * scale));
  return std::min(src, in_size - 1);
}

BilinearTap bilinear_tap(int64_t dst, int64_t in_size, int64_t out_size) {
  BilinearTap t;
  if (out_size == in_size) {  // PyTorch copies
    t.i0 = t.i1 = dst;
    return t;
  }
  // PyTorch 1.13: the scale is float32, but `scale * (dst + 0.5) - 0.5` promotes to double (0.5 is
  // a double literal) and lambda = src - i0 is rounded to float32 only at the end. Checked against
  // F.interpolate on 200 random size pairs (weights bit-exact).
  const float scale = static_cast<float>(in_size) / static_cast<float>(out_size);
  double src = static_cast<double>(scale) * (static_cast<double>(dst) + 0.5) - 0.5;
  if (src < 0) src = 0;
  t.i0 = std::min(static_cast<int64_t>(src), in_size - 1);  // floor: src >= 0
  t.i1 = t.i0 < in_size - 1 ? t.i0 + 1 : t.i0;
  t.l1 = static_cast<float>(std::min(std::max(src - static_cast<double>(t.i0), 0.0), 1.0));
  t.l0 = 1.f - t.l1;
  return t;
}

void resize_nearest(const ResizeParams& p, const float* x, float* y) {
  for (int64_t n = 0; n < p.n; ++n)
    for (int64_t oy = 0; oy < p.out_h; ++oy)
      for (int64_t ox = 0; ox < p.out_w; ++ox) {
        int64_t iy = nearest_source_index(oy, p.in_h, p.out_h);
        int64_t ix = nearest_source_index(ox, p.in_w, p.out_w);
        for (int64_t c = 0; c < p.channels; ++c)
          y[((n * p.out_h + oy) * p.out_w + ox) * p.channels + c] =
              x[((n * p.in_h + iy) * p.in_w + ix) * p.channels + c];
      }
}

void resize_bilinear(const ResizeParams& p, const float* x, float* y) {
  auto at = [&](int64_t n, int64_t iy, int64_t ix, int64_t c) {
    return x[((n * p.in_h + iy) * p.in_w + ix) * p.channels + c];
  };
  for (int64_t n = 0; n < p.n; ++n)
    for (int64_t oy = 0; oy < p.out_h; ++oy) {
      BilinearTap ty = bilinear_tap(oy, p.in_h, p.out_h);
      for (int64_t ox = 0; ox < p.out_w; ++ox) {
        BilinearTap tx = bilinear_tap(ox, p.in_w, p.out_w);
        for (int64_t c = 0; c < p.channels; ++c) {
          // PyTorch's order: h0 * (w0 * x00 + w1 * x01) + h1 * (w0 * x10 + w1 * x11).
          float top = tx.l0 * at(n, ty.i0, tx.i0, c) + tx.l1 * at(n, ty.i0, tx.i1, c);
          float bottom = tx.l0 * at(n, ty.i1, tx.i0, c) + tx.l1 * at(n, ty.i1, tx.i1, c);
          y[((n * p.out_h + oy) * p.out_w + ox) * p.channels + c] = ty.l0 * top + ty.l1 * bottom;
        }
      }
    }
}

}  // namespace mopt::kernels::reference
