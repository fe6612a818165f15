// AVX2+FMA build of the RoIAlign row (compiled with -mavx2 -mfma).
#include "kernels/cpu/multi_level_roi_align.h"
#include "kernels/cpu/multi_level_roi_align_impl.h"

namespace mopt::kernels::cpu {

void roi_align_row_avx2(const reference::RoIFeatureLevel& f, int channels,
                        const reference::RoIGeometry& g, int ph, int out_w, float* out) {
  roi_align_row_impl(f, channels, g, ph, out_w, out);
}

}  // namespace mopt::kernels::cpu
