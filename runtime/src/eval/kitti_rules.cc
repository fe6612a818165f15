#include "eval/kitti_rules.h"

#include <algorithm>
#include <limits>
#include <map>

namespace mopt::eval {

namespace {

constexpr double kEps = std::numeric_limits<double>::epsilon();

// A frame's segments of one class: indices into the TrackingFrame's gt / pred, and its pairs.
struct ClassView {
  std::vector<int> gt, pred;
  std::vector<const TrackingFrame::Pair*> pairs;
};

std::map<uint32_t, ClassView> by_class(const TrackingFrame& f) {
  std::map<uint32_t, ClassView> out;
  for (size_t i = 0; i < f.gt.size(); ++i)
    out[key_class(f.gt[i])].gt.push_back(static_cast<int>(i));
  for (size_t i = 0; i < f.pred.size(); ++i)
    out[key_class(f.pred[i])].pred.push_back(static_cast<int>(i));
  for (const auto& p : f.pairs) out[key_class(f.gt[p.gt])].pairs.push_back(&p);
  return out;
}

// Dense rows x cols matrix of a class view, indexed by position in view.gt / view.pred.
template <class Fn>
std::vector<double> dense(const ClassView& v, double fill, Fn value) {
  std::vector<double> m(v.gt.size() * v.pred.size(), fill);
  for (const auto* p : v.pairs) {
    const size_t r = std::find(v.gt.begin(), v.gt.end(), p->gt) - v.gt.begin();
    const size_t c = std::find(v.pred.begin(), v.pred.end(), p->pred) - v.pred.begin();
    m[r * v.pred.size() + c] = value(*p);
  }
  return m;
}

}  // namespace

TrackingFrame kitti_tracking_frame(const SegmentOverlaps& o, const ClassSet& classes) {
  auto thing = [&](SegKey k) { return classes.is_thing(static_cast<int>(key_class(k))); };
  TrackingFrame all;
  for (const auto& [g, a] : o.gt_area)
    if (thing(g)) all.gt.push_back(g);
  for (const auto& [p, a] : o.pred_area)
    if (thing(p)) all.pred.push_back(p);
  std::sort(all.gt.begin(), all.gt.end());
  std::sort(all.pred.begin(), all.pred.end());
  auto index = [](const std::vector<SegKey>& v, SegKey k) {
    return static_cast<int>(std::lower_bound(v.begin(), v.end(), k) - v.begin());
  };
  for (size_t j = 0; j < o.pairs.size(); ++j) {
    const SegKey g = o.pairs[j].gt, p = o.pairs[j].pred;
    if (!thing(g)) continue;
    // Plain IoU: the prediction's pixels on GT void stay in the union.
    const int64_t i = o.inter[j];
    const double iou =
        static_cast<double>(i) / static_cast<double>(o.gt_area.at(g) + o.pred_area.at(p) - i);
    all.pairs.push_back({index(all.gt, g), index(all.pred, p), iou});
  }
  std::sort(all.pairs.begin(), all.pairs.end(), [](const auto& a, const auto& b) {
    return a.gt != b.gt ? a.gt < b.gt : a.pred < b.pred;
  });
  // The removal: per class, Hungarian on IoU (pairs under 0.5 scored -10000); unmatched
  // predictions more than half on GT void go.
  std::vector<bool> keep(all.pred.size(), true);
  for (const auto& [c, v] : by_class(all)) {
    std::vector<bool> matched(v.pred.size(), false);
    if (!v.gt.empty() && !v.pred.empty()) {
      const auto score = dense(v, -10000.0, [](const TrackingFrame::Pair& p) {
        return p.iou < 0.5 - kEps ? -10000.0 : p.iou;
      });
      for (const auto& [r, col] :
           max_assignment(score, static_cast<int>(v.gt.size()), static_cast<int>(v.pred.size())))
        if (score[r * v.pred.size() + col] > kEps) matched[col] = true;
    }
    for (size_t j = 0; j < v.pred.size(); ++j) {
      const SegKey p = all.pred[v.pred[j]];
      auto it = o.pred_void.find(p);
      const double on_void = it == o.pred_void.end() ? 0.0 : static_cast<double>(it->second);
      if (!matched[j] && on_void / static_cast<double>(o.pred_area.at(p)) > 0.5 + kEps)
        keep[v.pred[j]] = false;
    }
  }
  TrackingFrame f;
  f.gt = all.gt;
  std::vector<int> new_index(all.pred.size(), -1);
  for (size_t j = 0; j < all.pred.size(); ++j)
    if (keep[j]) {
      new_index[j] = static_cast<int>(f.pred.size());
      f.pred.push_back(all.pred[j]);
    }
  for (const auto& p : all.pairs)
    if (new_index[p.pred] >= 0) f.pairs.push_back({p.gt, new_index[p.pred], p.iou});
  return f;
}

void clear_frame(const TrackingFrame& f, ClearState& state, std::vector<ClassStats>& stats) {
  for (const auto& [c, v] : by_class(f)) {
    if (c >= stats.size()) continue;
    ClassStats& s = stats[c];
    // TrackEval skips frames without GT or without predictions (the previous-frame matches stay).
    if (v.gt.empty() || v.pred.empty()) {
      s.fp += static_cast<int64_t>(v.pred.size());
      s.fn += static_cast<int64_t>(v.gt.size());
      continue;
    }
    auto& prev = state.prev_frame[c];
    const auto iou = dense(v, 0.0, [](const TrackingFrame::Pair& p) { return p.iou; });
    const auto score = dense(v, 0.0, [&](const TrackingFrame::Pair& p) {
      if (p.iou < 0.5 - kEps) return 0.0;
      auto it = prev.find(f.gt[p.gt]);
      const bool continues = it != prev.end() && it->second == f.pred[p.pred];
      return (continues ? 1000.0 : 0.0) + p.iou;
    });
    const size_t cols = v.pred.size();
    std::unordered_map<SegKey, SegKey> now;
    int64_t matches = 0;
    for (const auto& [r, col] :
         max_assignment(score, static_cast<int>(v.gt.size()), static_cast<int>(cols))) {
      const double sc = score[r * cols + col];
      if (sc <= kEps) continue;
      const SegKey g = f.gt[v.gt[r]], p = f.pred[v.pred[col]];
      ++matches;
      s.iou_sum += iou[r * cols + col];
      auto last = state.last_match.find(g);
      if (last != state.last_match.end() && last->second != p) s.ids += 1;
      state.last_match[g] = p;
      now[g] = p;
    }
    prev = std::move(now);
    s.tp += matches;
    s.fn += static_cast<int64_t>(v.gt.size()) - matches;
    s.fp += static_cast<int64_t>(cols) - matches;
  }
}

}  // namespace mopt::eval
