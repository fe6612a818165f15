#include "kernels/reference/nms.h"

namespace mopt::kernels::reference {

std::vector<int> nms(const std::vector<Box>& boxes, BoxConvention convention, float iou_threshold,
                     bool strict, int max_keep) {
  const int n = static_cast<int>(boxes.size());
  std::vector<bool> suppressed(n, false);
  std::vector<int> keep;
  for (int i = 0; i < n && static_cast<int>(keep.size()) < max_keep; ++i) {
    if (suppressed[i]) continue;
    keep.push_back(i);
    for (int j = i + 1; j < n; ++j) {
      const float iou = box_iou(convention, boxes[i], boxes[j]);
      if (strict ? iou > iou_threshold : iou >= iou_threshold) suppressed[j] = true;
    }
  }
  return keep;
}

}  // namespace mopt::kernels::reference
