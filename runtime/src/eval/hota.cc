#include "eval/hota.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <unordered_map>

#include "eval/metrics.h"
#include "mopt/postops.h"

namespace mopt::eval {

namespace {

constexpr double kEps = std::numeric_limits<double>::epsilon();

uint64_t id_pair(int g, int p) {
  return (static_cast<uint64_t>(static_cast<uint32_t>(g)) << 32) | static_cast<uint32_t>(p);
}

// One class's detections over one sequence: per frame the GT and predicted id indices (dense, per
// class) and the overlapping pairs.
struct ClassFrames {
  struct Frame {
    std::vector<int> gt, pred;
    std::vector<TrackingFrame::Pair> pairs;  // indices into this frame's gt / pred
  };
  std::vector<Frame> frames;
  int num_gt_ids = 0, num_pred_ids = 0;
  int64_t gt_dets = 0, pred_dets = 0;
};

std::map<uint32_t, ClassFrames> split_by_class(const std::vector<TrackingFrame>& frames) {
  std::map<uint32_t, ClassFrames> out;
  std::map<uint32_t, std::unordered_map<SegKey, int>> gt_ids, pred_ids;
  for (const auto& f : frames) {
    // Index of each segment of this frame within its class's frame.
    std::vector<int> gt_pos(f.gt.size()), pred_pos(f.pred.size());
    std::map<uint32_t, ClassFrames::Frame*> cur;
    auto frame_of = [&](uint32_t c) {
      auto it = cur.find(c);
      if (it != cur.end()) return it->second;
      ClassFrames& cf = out[c];
      cf.frames.resize(frames.size());
      ClassFrames::Frame* fr = &cf.frames[&f - frames.data()];
      cur[c] = fr;
      return fr;
    };
    for (size_t i = 0; i < f.gt.size(); ++i) {
      const uint32_t c = key_class(f.gt[i]);
      ClassFrames::Frame* fr = frame_of(c);
      auto [it, added] = gt_ids[c].try_emplace(f.gt[i], out[c].num_gt_ids);
      if (added) ++out[c].num_gt_ids;
      gt_pos[i] = static_cast<int>(fr->gt.size());
      fr->gt.push_back(it->second);
      ++out[c].gt_dets;
    }
    for (size_t i = 0; i < f.pred.size(); ++i) {
      const uint32_t c = key_class(f.pred[i]);
      ClassFrames::Frame* fr = frame_of(c);
      auto [it, added] = pred_ids[c].try_emplace(f.pred[i], out[c].num_pred_ids);
      if (added) ++out[c].num_pred_ids;
      pred_pos[i] = static_cast<int>(fr->pred.size());
      fr->pred.push_back(it->second);
      ++out[c].pred_dets;
    }
    for (const auto& p : f.pairs)
      cur[key_class(f.gt[p.gt])]->pairs.push_back({gt_pos[p.gt], pred_pos[p.pred], p.iou});
  }
  return out;
}

void add_class_sequence(const ClassFrames& cf, HotaStats& s) {
  const int ng = cf.num_gt_ids, np = cf.num_pred_ids;
  if (cf.pred_dets == 0 || cf.gt_dets == 0) {
    // TrackEval's early exits: everything is an FN (or FP); LocA 1 weighs nothing at TP 0.
    for (int a = 0; a < kHotaAlphas; ++a) {
      s.fn[a] += static_cast<double>(cf.gt_dets);
      s.fp[a] += static_cast<double>(cf.pred_dets);
    }
    s.idfn += cf.gt_dets;
    s.idfp += cf.pred_dets;
    return;
  }
  // Pass 1: per-id detection counts, the IoU-normalised potential matches (HOTA) and the frames
  // where a pair reaches IoU 0.5 (identity metrics).
  std::vector<double> gt_count(ng, 0.0), pred_count(np, 0.0);
  std::unordered_map<uint64_t, double> potential;
  std::vector<double> id_potential(static_cast<size_t>(ng) * np, 0.0);
  for (const auto& fr : cf.frames) {
    for (int g : fr.gt) gt_count[g] += 1;
    for (int p : fr.pred) pred_count[p] += 1;
    std::vector<double> row_sum(fr.gt.size(), 0.0), col_sum(fr.pred.size(), 0.0);
    for (const auto& pr : fr.pairs) {
      row_sum[pr.gt] += pr.iou;
      col_sum[pr.pred] += pr.iou;
    }
    for (const auto& pr : fr.pairs) {
      const double denom = row_sum[pr.gt] + col_sum[pr.pred] - pr.iou;
      if (denom > kEps) potential[id_pair(fr.gt[pr.gt], fr.pred[pr.pred])] += pr.iou / denom;
      if (pr.iou >= 0.5)
        id_potential[static_cast<size_t>(fr.gt[pr.gt]) * np + fr.pred[pr.pred]] += 1;
    }
  }
  // Pass 2: per frame, the assignment maximising global alignment x IoU, then the counts per alpha.
  std::array<double, kHotaAlphas> tp{}, loca{};
  std::vector<std::unordered_map<uint64_t, double>> matches(kHotaAlphas);
  for (const auto& fr : cf.frames) {
    const int rows = static_cast<int>(fr.gt.size()), cols = static_cast<int>(fr.pred.size());
    if (rows == 0 || cols == 0) {
      for (int a = 0; a < kHotaAlphas; ++a) {
        s.fn[a] += rows;
        s.fp[a] += cols;
      }
      continue;
    }
    std::vector<double> sim(static_cast<size_t>(rows) * cols, 0.0), score(sim.size(), 0.0);
    for (const auto& pr : fr.pairs) {
      const int g = fr.gt[pr.gt], p = fr.pred[pr.pred];
      const double pot = potential[id_pair(g, p)];
      const double align = pot / (gt_count[g] + pred_count[p] - pot);
      const size_t at = static_cast<size_t>(pr.gt) * cols + pr.pred;
      sim[at] = pr.iou;
      score[at] = align * pr.iou;
    }
    const auto assigned = max_assignment(score, rows, cols);
    for (int a = 0; a < kHotaAlphas; ++a) {
      const double alpha = hota_alpha(a);
      int matched = 0;
      for (const auto& [r, c] : assigned) {
        const double v = sim[static_cast<size_t>(r) * cols + c];
        if (v < alpha - kEps) continue;
        ++matched;
        loca[a] += v;
        matches[a][id_pair(fr.gt[r], fr.pred[c])] += 1;
      }
      tp[a] += matched;
      s.fn[a] += rows - matched;
      s.fp[a] += cols - matched;
    }
  }
  for (int a = 0; a < kHotaAlphas; ++a) {
    double ass = 0;
    for (const auto& [k, m] : matches[a]) {
      const int g = static_cast<int>(k >> 32), p = static_cast<int>(k & 0xFFFFFFFFu);
      ass += m * (m / std::max(1.0, gt_count[g] + pred_count[p] - m));
    }
    const double assa = ass / std::max(1.0, tp[a]);
    const double loc = std::max(1e-10, loca[a]) / std::max(1e-10, tp[a]);
    s.tp[a] += tp[a];
    s.assa_tp[a] += assa * tp[a];
    s.loca_tp[a] += loc * tp[a];
  }
  // Identity: the one-to-one id assignment with the most IoU >= 0.5 frames in common.
  int64_t idtp = 0;
  for (const auto& [g, p] : max_assignment(id_potential, ng, np))
    idtp += static_cast<int64_t>(id_potential[static_cast<size_t>(g) * np + p]);
  s.idtp += idtp;
  s.idfn += cf.gt_dets - idtp;
  s.idfp += cf.pred_dets - idtp;
}

}  // namespace

std::vector<std::pair<int, int>> max_assignment(const std::vector<double>& weight, int rows,
                                                int cols) {
  std::vector<double> cost(weight.size());
  for (size_t i = 0; i < weight.size(); ++i) cost[i] = -weight[i];
  const std::vector<int> col_of = hungarian(cost, rows, cols);
  std::vector<std::pair<int, int>> out;
  for (int r = 0; r < rows; ++r)
    if (col_of[r] >= 0) out.emplace_back(r, col_of[r]);
  return out;
}

double hota_alpha(int a) { return 0.05 + a * 0.05; }

bool HotaStats::empty() const {
  for (int a = 0; a < kHotaAlphas; ++a)
    if (tp[a] + fn[a] + fp[a] > kEps) return false;
  return idtp + idfn + idfp == 0;
}

void add_tracking_sequence(const std::vector<TrackingFrame>& frames,
                           std::vector<HotaStats>& stats) {
  for (const auto& [c, cf] : split_by_class(frames))
    if (c < stats.size()) add_class_sequence(cf, stats[c]);
}

HotaScores hota_scores(const HotaStats& s) {
  HotaScores r;
  for (int a = 0; a < kHotaAlphas; ++a) {
    const double assa = s.assa_tp[a] / std::max(1.0, s.tp[a]);
    const double deta = s.tp[a] / std::max(1.0, s.tp[a] + s.fn[a] + s.fp[a]);
    r.assa += assa;
    r.deta += deta;
    r.hota += std::sqrt(deta * assa);
    r.loca += std::max(1e-10, s.loca_tp[a]) / std::max(1e-10, s.tp[a]);
  }
  for (double* v : {&r.hota, &r.deta, &r.assa, &r.loca}) *v /= kHotaAlphas;
  const double tp = static_cast<double>(s.idtp), fn = static_cast<double>(s.idfn),
               fp = static_cast<double>(s.idfp);
  r.idf1 = tp / std::max(1.0, tp + 0.5 * fp + 0.5 * fn);
  r.idr = tp / std::max(1.0, tp + fn);
  r.idp = tp / std::max(1.0, tp + fp);
  return r;
}

}  // namespace mopt::eval
