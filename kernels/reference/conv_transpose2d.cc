#include "kernels/reference/conv_transpose2d.h"

#include <vector>

#include "kernels/reference/conv2d.h"

namespace mopt::kernels::reference {

void conv_transpose2d(const ConvTranspose2dParams& p, const float* x, const float* w,
                      const float* bias, float* y) {
  // Scatter form, exactly as the definition reads, accumulated in double.
  std::vector<double> acc(static_cast<size_t>(p.n * p.oh * p.ow * p.cout), 0.0);
  for (int64_t n = 0; n < p.n; ++n)
    for (int64_t iy = 0; iy < p.h; ++iy)
      for (int64_t ix = 0; ix < p.w; ++ix)
        for (int ky = 0; ky < p.kh; ++ky) {
          const int64_t oy = iy * p.stride_h + ky - p.pad_top;
          if (oy < 0 || oy >= p.oh) continue;
          for (int kx = 0; kx < p.kw; ++kx) {
            const int64_t ox = ix * p.stride_w + kx - p.pad_left;
            if (ox < 0 || ox >= p.ow) continue;
            const float* xp = x + ((n * p.h + iy) * p.w + ix) * p.cin;
            double* yp = acc.data() + ((n * p.oh + oy) * p.ow + ox) * p.cout;
            for (int64_t co = 0; co < p.cout; ++co) {
              const float* wp = w + ((co * p.kh + ky) * p.kw + kx) * p.cin;
              double s = 0;
              for (int64_t ci = 0; ci < p.cin; ++ci) s += double(xp[ci]) * double(wp[ci]);
              yp[co] += s;
            }
          }
        }
  for (size_t i = 0; i < acc.size(); ++i) {
    const int64_t co = static_cast<int64_t>(i) % p.cout;
    y[i] = activate(static_cast<float>(acc[i] + (bias ? bias[co] : 0.f)), p.act, p.leaky_slope);
  }
}

}  // namespace mopt::kernels::reference
