// MOPT panoptic fusion (its rules: docs/postops.md). exporter/mopt_export/fusion_ref.py implements
// the same arithmetic, operation for operation, so that the parity test can require identical maps:
// keep the two in step.
#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <string>

#include "mopt/error.h"
#include "mopt/postops.h"
#include "mopt/thread_pool.h"

namespace mopt {
namespace {

// First pixel index whose centre (index + 0.5) is >= edge, clamped to [0, size]. Exact: index + 0.5
// is exact in float and double, and ceil(edge - 0.5) in double is the smallest such integer.
int first_centre_at_or_after(float edge, int size) {
  const double e = std::clamp(static_cast<double>(edge), -1.0, static_cast<double>(size) + 1.0);
  return std::clamp(static_cast<int>(std::ceil(e - 0.5)), 0, size);
}

double sigmoid(double x) { return 1.0 / (1.0 + std::exp(-x)); }

// Grid cell clamp(floor + 1, 0, P - 2), clamped in float first: a box a few ulps wide gives a
// floor of 1e30 or inf, and static_cast<int> of that is undefined (UBSan; on x86 INT_MIN). Same
// result as the plain formula for every in-range value. NaN goes to cell 0 (its weight is NaN, and
// a NaN logit is never "on" nor wins a pixel).
int cell_of(float floor_value, int P) {
  if (!(floor_value >= -1.f)) return 0;
  if (floor_value >= static_cast<float>(P - 3)) return P - 2;
  return static_cast<int>(floor_value) + 1;
}

std::string det_name(int d) { return "detection " + std::to_string(d); }

void validate(const FusionParams& p, const SemanticLogits& sem, int height, int width,
              const Detections& dets) {
  if (p.num_stuff < 0 || p.num_thing < 0 || p.num_stuff + p.num_thing < 1 ||
      p.num_stuff + p.num_thing > 255) {
    throw Error("fusion: num_stuff + num_thing must be in [1, 255], got " +
                std::to_string(p.num_stuff) + " + " + std::to_string(p.num_thing));
  }
  if (!(p.mask_logit_scale > 0) || !(p.overlap_thr >= 0) || p.min_stuff_area < 0 ||
      !std::isfinite(p.u_p)) {
    throw Error(
        "fusion: bad parameters (mask_logit_scale > 0, overlap_thr >= 0, u_a >= 0, finite u_p)");
  }
  if (sem.data == nullptr) throw Error("fusion: semantic logits are missing");
  if (sem.channels != p.num_stuff + p.num_thing) {
    throw Error("fusion: semantic logits have " + std::to_string(sem.channels) +
                " channels, the classes need " + std::to_string(p.num_stuff + p.num_thing));
  }
  if (height <= 0 || width <= 0 || height > sem.height || width > sem.width) {
    throw Error("fusion: frame size " + std::to_string(width) + "x" + std::to_string(height) +
                " does not fit in the semantic logits (" + std::to_string(sem.width) + "x" +
                std::to_string(sem.height) + ")");
  }
  if (dets.count < 0) throw Error("fusion: negative detection count");
  if (dets.count == 0) return;
  if (!dets.boxes || !dets.scores || !dets.classes || !dets.mask_logits) {
    throw Error("fusion: " + std::to_string(dets.count) +
                " detections but boxes, scores, classes or mask logits are missing");
  }
  for (int d = 0; d < dets.count; ++d) {
    if (!std::isfinite(dets.scores[d]))
      throw Error("fusion: " + det_name(d) + " has a non-finite score");
    for (int k = 0; k < 4; ++k) {
      if (!std::isfinite(dets.boxes[4 * d + k])) {
        throw Error("fusion: " + det_name(d) + " has a non-finite box");
      }
    }
    if (dets.classes[d] < 0 || dets.classes[d] >= p.num_thing) {
      throw Error("fusion: " + det_name(d) + " has thing label " + std::to_string(dets.classes[d]) +
                  ", expected 0.." + std::to_string(p.num_thing - 1));
    }
    const float* m = dets.mask_logits + static_cast<size_t>(d) * kMaskSize * kMaskSize;
    for (int k = 0; k < kMaskSize * kMaskSize; ++k) {
      if (!std::isfinite(m[k]))
        throw Error("fusion: " + det_name(d) + " has non-finite mask logits");
    }
  }
}

}  // namespace

Fusion::Fusion(const FusionParams& params) : params_(params) {}

void Fusion::run(const SemanticLogits& sem, int height, int width, const Detections& dets,
                 FusionResult& out) {
  validate(params_, sem, height, width, dets);
  const int H = height, W = width, C = sem.channels, S = params_.num_stuff;
  const size_t N = static_cast<size_t>(H) * W;
  const double neg_inf = -std::numeric_limits<double>::infinity();

  PanopticFrame& frame = out.frame;
  frame.class_map.create(H, W, CV_8UC1);
  frame.track_map.create(H, W, CV_32SC1);
  frame.track_map.setTo(0);
  out.segment_map.create(H, W, CV_32SC1);
  frame.segments.clear();
  out.detection.clear();
  best_.resize(N);
  winner_.resize(N);
  occupied_.assign(N, 0);

  // Stuff pass: the best stuff logit per pixel (the instances must beat it), and the full semantic
  // argmax, which gives the class of the pixels that stuff wins. The logits are cropped, not
  // resized.
  uint8_t* cls = frame.class_map.ptr<uint8_t>();
  parallel_for(H, current_thread_pool().threads(), [&](int64_t i_index) {
    const int i = static_cast<int>(i_index);
    const float* row = sem.data + static_cast<size_t>(i) * sem.width * C;
    for (int j = 0; j < W; ++j) {
      const float* l = row + static_cast<size_t>(j) * C;
      int arg = 0;
      for (int c = 1; c < C; ++c) {
        if (l[c] > l[arg]) arg = c;
      }
      // Max in float, then widened: the same value as a max over the widened logits.
      float stuff_max = S > 0 ? l[0] : 0.0f;
      for (int c = 1; c < S; ++c) stuff_max = std::max(stuff_max, l[c]);
      const double stuff_best = S > 0 ? static_cast<double>(stuff_max) : neg_inf;
      const size_t p = static_cast<size_t>(i) * W + j;
      best_[p] = stuff_best;
      winner_[p] = -1;
      cls[p] = static_cast<uint8_t>(arg);
    }
  });

  // Candidates: score > u_p and a box of positive width and height, by descending score (ties:
  // lower index).
  order_.clear();
  for (int d = 0; d < dets.count; ++d) {
    const float* b = dets.boxes + 4 * d;
    if (dets.scores[d] > params_.u_p && b[2] - b[0] > 0 && b[3] - b[1] > 0) order_.push_back(d);
  }
  std::stable_sort(order_.begin(), order_.end(),
                   [&](int a, int b) { return dets.scores[a] > dets.scores[b]; });

  kept_.clear();
  for (int d : order_) {
    const float* b = dets.boxes + 4 * d;
    const float x1 = b[0], y1 = b[1], x2 = b[2], y2 = b[3];
    const float bw = x2 - x1, bh = y2 - y1;
    // Box region: pixels whose centre lies in [x1, x2) x [y1, y2).
    const int c0 = first_centre_at_or_after(x1, W), c1 = first_centre_at_or_after(x2, W);
    const int r0 = first_centre_at_or_after(y1, H), r1 = first_centre_at_or_after(y2, H);
    const int rw = std::max(c1 - c0, 0), rh = std::max(r1 - r0, 0);
    pasted_.resize(static_cast<size_t>(rw) * rh);

    // Paste: bilinear sampling of the 28x28 logits at u = 28 * (centre - x1) / w - 0.5, cells
    // outside read 0 (a zero border around a copy of the grid). The column terms do not depend on
    // the row: computed once.
    const float* m = dets.mask_logits + static_cast<size_t>(d) * kMaskSize * kMaskSize;
    constexpr int P = kMaskSize + 2;
    float grid[P * P] = {};
    for (int k = 0; k < kMaskSize; ++k) {
      std::copy(m + k * kMaskSize, m + (k + 1) * kMaskSize, grid + (k + 1) * P + 1);
    }
    col_cell_.resize(rw);
    col_dx_.resize(rw);
    for (int j = c0; j < c1; ++j) {
      const float u = 28.0f * ((static_cast<float>(j) + 0.5f) - x1) / bw - 0.5f;
      const float lf = std::floor(u);
      col_cell_[j - c0] = cell_of(lf, P);  // u in [-0.5, 27.5)
      col_dx_[j - c0] = u - lf;
    }
    int64_t area = 0, inter = 0;
    for (int i = r0; i < r1; ++i) {
      const float v = 28.0f * ((static_cast<float>(i) + 0.5f) - y1) / bh - 0.5f;
      const float kf = std::floor(v);
      const int k = cell_of(kf, P);
      const float dy = v - kf;
      const float* g0 = grid + k * P;
      const float* g1 = g0 + P;
      float* out_row = pasted_.data() + static_cast<size_t>(i - r0) * rw;
      const uint8_t* occ = occupied_.data() + static_cast<size_t>(i) * W + c0;
      for (int q = 0; q < rw; ++q) {
        const int l = col_cell_[q];
        const float dx = col_dx_[q];
        const float top = (1.0f - dx) * g0[l] + dx * g0[l + 1];
        const float bot = (1.0f - dx) * g1[l] + dx * g1[l + 1];
        const float val = (1.0f - dy) * top + dy * bot;
        out_row[q] = val;
        // sigmoid(val) > 0.5 is tested as val > 0: exact, and the same in the Python reference.
        const bool on = val > 0.0f;
        area += on;
        inter += on & occ[q];
      }
    }
    // Overlap rule. An empty mask has ratio 0/0: the test is false and the instance is kept.
    if (area > 0 && static_cast<double>(inter) / static_cast<double>(area) >
                        static_cast<double>(params_.overlap_thr)) {
      continue;
    }
    const int k_index = static_cast<int>(kept_.size());
    kept_.push_back(d);
    const int sem_channel = S + dets.classes[d];
    for (int i = r0; i < r1; ++i) {
      for (int j = c0; j < c1; ++j) {
        const size_t p = static_cast<size_t>(i) * W + j;
        const float val = pasted_[static_cast<size_t>(i - r0) * rw + (j - c0)];
        if (val > 0.0f) occupied_[p] = 1;
        const double bd = static_cast<double>(params_.mask_logit_scale * val);
        const double bs = static_cast<double>(
            sem.data[(static_cast<size_t>(i) * sem.width + j) * C + sem_channel]);
        // Skip the exps where the instance cannot win: sigmoid sum <= 2 (also after rounding), so
        // fused <= 2 (bd + bs) when bd + bs > 0, and fused <= 0 otherwise. Exact: it changes no
        // result.
        const double sum = bd + bs;
        if (sum > 0 ? 2.0 * sum <= best_[p] : best_[p] >= 0) continue;
        const double fused = (sigmoid(bd) + sigmoid(bs)) * sum;
        // Strict '>': on ties stuff wins, then the earlier (higher-scoring) instance, like argmax.
        if (fused > best_[p]) {
          best_[p] = fused;
          winner_[p] = k_index;
        }
      }
    }
  }

  // Areas: instances by the fused argmax; stuff by the semantic argmax, where a thing class is
  // void.
  const int K = static_cast<int>(kept_.size());
  area_.assign(static_cast<size_t>(K) + S, 0);
  for (size_t p = 0; p < N; ++p) {
    if (winner_[p] >= 0) {
      ++area_[winner_[p]];
    } else if (cls[p] < S) {
      ++area_[K + cls[p]];
    }
  }
  seg_of_.assign(static_cast<size_t>(K) + S, -1);
  for (int k = 0; k < K; ++k) {
    if (area_[k] == 0) continue;  // an instance that wins no pixel is no segment
    const int d = kept_[k];
    const float* b = dets.boxes + 4 * d;
    Segment s;
    s.class_id = S + dets.classes[d];
    s.is_thing = true;
    s.score = dets.scores[d];
    s.box = cv::Rect2f(b[0], b[1], b[2] - b[0], b[3] - b[1]);
    s.area = area_[k];
    seg_of_[k] = static_cast<int>(frame.segments.size());
    frame.segments.push_back(s);
    out.detection.push_back(d);
  }
  for (int c = 0; c < S; ++c) {
    const int64_t a = area_[K + c];
    if (a == 0 || a < params_.min_stuff_area) continue;
    Segment s;
    s.class_id = c;
    s.area = a;
    seg_of_[K + c] = static_cast<int>(frame.segments.size());
    frame.segments.push_back(s);
    out.detection.push_back(-1);
  }

  // Final maps, and the bounding boxes of the stuff segments.
  const int num_segments = static_cast<int>(frame.segments.size());
  std::vector<int> x_lo(num_segments, W), x_hi(num_segments, -1), y_lo(num_segments, H),
      y_hi(num_segments, -1);
  int32_t* seg = out.segment_map.ptr<int32_t>();
  for (int i = 0; i < H; ++i) {
    for (int j = 0; j < W; ++j) {
      const size_t p = static_cast<size_t>(i) * W + j;
      int s = -1;
      if (winner_[p] >= 0) {
        s = seg_of_[winner_[p]];
      } else if (cls[p] < S) {
        s = seg_of_[K + cls[p]];
      }
      seg[p] = s;
      if (s < 0) {
        cls[p] = kVoidClass;
        continue;
      }
      cls[p] = static_cast<uint8_t>(frame.segments[s].class_id);
      x_lo[s] = std::min(x_lo[s], j);
      x_hi[s] = std::max(x_hi[s], j);
      y_lo[s] = std::min(y_lo[s], i);
      y_hi[s] = std::max(y_hi[s], i);
    }
  }
  for (int s = 0; s < num_segments; ++s) {
    Segment& g = frame.segments[s];
    if (g.is_thing) continue;
    g.box = cv::Rect2f(static_cast<float>(x_lo[s]), static_cast<float>(y_lo[s]),
                       static_cast<float>(x_hi[s] - x_lo[s] + 1),
                       static_cast<float>(y_hi[s] - y_lo[s] + 1));
  }
}

void paint_track_map(FusionResult& fused) {
  PanopticFrame& frame = fused.frame;
  const cv::Mat& seg = fused.segment_map;
  frame.track_map.create(seg.rows, seg.cols, CV_32SC1);
  const int32_t* s = seg.ptr<int32_t>();
  int32_t* t = frame.track_map.ptr<int32_t>();
  const size_t n = static_cast<size_t>(seg.rows) * seg.cols;
  const int num_segments = static_cast<int>(frame.segments.size());
  for (size_t p = 0; p < n; ++p) {
    const int k = s[p];
    t[p] =
        (k >= 0 && k < num_segments && frame.segments[k].is_thing) ? frame.segments[k].track_id : 0;
  }
}

}  // namespace mopt
