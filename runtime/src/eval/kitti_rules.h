// `mopt eval --mots-rules kitti`: the KITTI-MOTS benchmark's rules as TrackEval applies them
// (datasets/kitti_mots.py, metrics/clear.py), for the MOTS rows and HOTA/IDF1. The IoU is the plain
// mask IoU (a prediction's pixels on GT void stay in the union); an unmatched prediction (no GT of
// its class at IoU >= 0.5 in the Hungarian matching) with more than half of its pixels on GT void
// is removed; CLEAR matching prefers, per GT, the prediction it matched in the previous frame.
#pragma once

#include <unordered_map>
#include <vector>

#include "eval/hota.h"
#include "eval/metrics.h"

namespace mopt::eval {

// One frame's thing segments under the KITTI rules (the removed predictions left out), with the
// plain IoU of each overlapping same-class pair, from the frame's segment_overlaps (crowd mapped to
// void).
TrackingFrame kitti_tracking_frame(const SegmentOverlaps& overlaps, const ClassSet& classes);

// CLEAR on one frame: adds TP, FP, FN, the IoU sum of the TPs (MOTP_sum) and IDSW per class.
void clear_frame(const TrackingFrame& frame, ClearState& state, std::vector<ClassStats>& stats);

}  // namespace mopt::eval
