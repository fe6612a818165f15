#include "kernels/cpu/multi_level_roi_align.h"

#define MOPT_ISA_SUFFIX(name) name##_scalar
#include "kernels/cpu/multi_level_roi_align_impl.h"
#undef MOPT_ISA_SUFFIX
#include "mopt/thread_pool.h"

namespace mopt::kernels::cpu {

void multi_level_roi_align(Isa isa, const MultiLevelRoIAlignAttrs& attrs,
                           const reference::RoIFeatureLevel* levels, int num_levels, int channels,
                           const float* boxes, int64_t num_boxes, float* output, int num_threads) {
  const RoIRowFn row = MOPT_ISA_VARIANTS(roi_align_row).at(isa);
  const int OH = attrs.output_h, OW = attrs.output_w;
  const int64_t rows = num_boxes * OH;
  const int64_t row_size = static_cast<int64_t>(OW) * channels;
  parallel_for(rows, num_threads, [&](int64_t t) {
    const int64_t r = t / OH;
    const int ph = static_cast<int>(t % OH);
    const reference::Box box{boxes[r * 4], boxes[r * 4 + 1], boxes[r * 4 + 2], boxes[r * 4 + 3]};
    const int l = reference::roi_level(attrs, num_levels, box);
    const reference::RoIGeometry g =
        reference::roi_geometry(attrs, attrs.strides[l], box, levels[l].height, levels[l].width);
    row(levels[l], channels, g, ph, OW, output + t * row_size);
  });
}

}  // namespace mopt::kernels::cpu
