// HOTA (Luiten et al., IJCV 2021: DetA, AssA, LocA over the localisation thresholds alpha) and the
// identity metrics IDF1 / IDR / IDP (Ristani et al. 2016) for thing classes, as TrackEval computes
// them (metrics/hota.py, metrics/identity.py), on the segment IoUs of eval/metrics.h. docs/eval.md
// gives the formulas.
#pragma once

#include <array>
#include <cstdint>
#include <utility>
#include <vector>

namespace mopt::eval {

using SegKey = uint32_t;

// alpha = 0.05 + 0.05 a for a = 0..18, as numpy's arange(0.05, 0.99, 0.05) computes them.
constexpr int kHotaAlphas = 19;
double hota_alpha(int a);

// One frame's thing segments (keys of eval/metrics.h) and the IoU of each overlapping same-class
// (GT, prediction) pair.
struct TrackingFrame {
  struct Pair {
    int gt, pred;  // indices into gt / pred
    double iou;
  };
  std::vector<SegKey> gt, pred;
  std::vector<Pair> pairs;
};

// One class's sufficient statistics over the sequences evaluated so far (TrackEval's
// combine_sequences sums the counts and weights AssA and LocA by each sequence's HOTA_TP).
struct HotaStats {
  std::array<double, kHotaAlphas> tp{}, fn{}, fp{};
  std::array<double, kHotaAlphas> assa_tp{}, loca_tp{};  // sum over sequences of AssA*TP, LocA*TP
  int64_t idtp = 0, idfn = 0, idfp = 0;
  bool empty() const;  // no GT and no predicted detection
};

// Evaluates one sequence (frames in order) and adds each class's statistics to
// stats[class id]; `num_classes` is stats' size.
void add_tracking_sequence(const std::vector<TrackingFrame>& frames, std::vector<HotaStats>& stats);

// The one-to-one assignment of a dense rows x cols weight matrix (row-major) with the largest total
// weight (scipy's linear_sum_assignment on -weight): (row, col) pairs, min(rows, cols) of them.
std::vector<std::pair<int, int>> max_assignment(const std::vector<double>& weight, int rows,
                                                int cols);

struct HotaScores {
  double hota = 0, deta = 0, assa = 0, loca = 0;  // means over alpha
  double idf1 = 0, idr = 0, idp = 0;
};
HotaScores hota_scores(const HotaStats& stats);

}  // namespace mopt::eval
