// The pairing of ground-truth and predicted frames, by (sequence, frame number).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "datasets/readers.h"

namespace mopt::eval {

using datasets::FrameRef;

// A GT frame with its prediction (nullptr where it is missing and `missing_empty` was asked for).
struct FramePair {
  const FrameRef* gt = nullptr;
  const FrameRef* pred = nullptr;
};
struct Pairing {
  std::vector<FramePair> pairs;
  std::vector<std::string> notes;  // e.g. that single sequences with different names were paired
  int64_t missing = 0;             // GT frames without a prediction
  int64_t unpaired_predictions = 0;
};
// Pairs by (sequence, frame number), never by position. Throws, naming the frames, when a
// prediction is missing and `missing_empty` is false.
Pairing pair_frames(const std::vector<FrameRef>& gt, const std::vector<FrameRef>& pred,
                    bool missing_empty);

}  // namespace mopt::eval
