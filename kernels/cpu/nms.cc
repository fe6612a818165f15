#include "kernels/cpu/nms.h"

#include <algorithm>
#include <cstring>

namespace mopt::kernels::cpu {

namespace {

// Same arithmetic, in the same order, as reference::box_iou.
template <bool kStrict>
void suppress_after(const NmsBoxes& b, int i, int n, float off, float thr,
                    uint8_t* __restrict sup) {
  const float ix1 = b.x1[i], iy1 = b.y1[i], ix2 = b.x2[i], iy2 = b.y2[i], ia = b.area[i];
  const float* __restrict x1 = b.x1;
  const float* __restrict y1 = b.y1;
  const float* __restrict x2 = b.x2;
  const float* __restrict y2 = b.y2;
  const float* __restrict area = b.area;
  for (int j = i + 1; j < n; ++j) {
    const float w = std::max(std::min(ix2, x2[j]) - std::max(ix1, x1[j]) + off, 0.f);
    const float h = std::max(std::min(iy2, y2[j]) - std::max(iy1, y1[j]) + off, 0.f);
    const float inter = w * h;
    const float iou = inter / (ia + area[j] - inter);
    sup[j] |= static_cast<uint8_t>(kStrict ? iou > thr : iou >= thr);
  }
}

}  // namespace

int nms_sorted(const NmsBoxes& b, int n, float off, float iou_threshold, bool strict, int max_keep,
               uint8_t* suppressed, int32_t* keep) {
  std::memset(suppressed, 0, static_cast<size_t>(std::max(n, 0)));
  int kept = 0;
  for (int i = 0; i < n && kept < max_keep; ++i) {
    if (suppressed[i]) continue;
    keep[kept++] = i;
    if (kept == max_keep) break;  // nothing later can be kept
    if (strict)
      suppress_after<true>(b, i, n, off, iou_threshold, suppressed);
    else
      suppress_after<false>(b, i, n, off, iou_threshold, suppressed);
  }
  return kept;
}

}  // namespace mopt::kernels::cpu
