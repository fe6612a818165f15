#include "kernels/reference/conv2d.h"

namespace mopt::kernels::reference {

void conv2d(const Conv2dParams& p, const float* x, const float* w, const float* bias,
            const float* residual, float* y) {
  const int64_t cin_g = p.cin / p.groups, cout_g = p.cout / p.groups;
  for (int64_t n = 0; n < p.n; ++n)
    for (int64_t oy = 0; oy < p.oh; ++oy)
      for (int64_t ox = 0; ox < p.ow; ++ox)
        for (int64_t co = 0; co < p.cout; ++co) {
          const int64_t g = co / cout_g;
          double acc = bias ? bias[co] : 0.0;
          for (int ky = 0; ky < p.kh; ++ky) {
            const int64_t iy = oy * p.stride_h + ky * p.dilation_h - p.pad_top;
            if (iy < 0 || iy >= p.h) continue;
            for (int kx = 0; kx < p.kw; ++kx) {
              const int64_t ix = ox * p.stride_w + kx * p.dilation_w - p.pad_left;
              if (ix < 0 || ix >= p.w) continue;
              const float* xp = x + ((n * p.h + iy) * p.w + ix) * p.cin + g * cin_g;
              const float* wp = w + ((co * p.kh + ky) * p.kw + kx) * cin_g;
              for (int64_t ci = 0; ci < cin_g; ++ci) acc += double(xp[ci]) * double(wp[ci]);
            }
          }
          const int64_t o = ((n * p.oh + oy) * p.ow + ox) * p.cout + co;
          float v = activate(static_cast<float>(acc), p.act, p.leaky_slope);
          if (residual) v += residual[o];
          y[o] = v;
        }
}

}  // namespace mopt::kernels::reference
