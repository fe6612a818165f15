// Reference greedy NMS over boxes already in score order.
#pragma once

#include <vector>

#include "kernels/reference/box_coding.h"

namespace mopt::kernels::reference {

// Returns the positions (into `boxes`) kept, in order, at most `max_keep`. Box j is suppressed by
// an earlier kept box i when IoU > iou_threshold (strict) or IoU >= iou_threshold (!strict).
std::vector<int> nms(const std::vector<Box>& boxes, BoxConvention convention, float iou_threshold,
                     bool strict, int max_keep);

}  // namespace mopt::kernels::reference
