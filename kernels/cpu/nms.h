// Fast greedy NMS over boxes already in score order, structure-of-arrays so the IoU loop
// vectorises.
#pragma once

#include <cstdint>

namespace mopt::kernels::cpu {

struct NmsBoxes {
  const float *x1, *y1, *x2, *y2, *area;  // area = (x2 - x1 + off) * (y2 - y1 + off)
};

// Writes the kept positions to `keep` (in order) and returns their count (at most max_keep; stops
// early once max_keep are kept). `suppressed` is n bytes of scratch. off = 1 for the legacy +1
// convention, else 0.
int nms_sorted(const NmsBoxes& b, int n, float off, float iou_threshold, bool strict, int max_keep,
               uint8_t* suppressed, int32_t* keep);

}  // namespace mopt::kernels::cpu
