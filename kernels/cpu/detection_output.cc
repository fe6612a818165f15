#include "kernels/cpu/detection_output.h"

#include <algorithm>
#include <cmath>

#include "kernels/cpu/nms.h"
#include "kernels/reference/box_coding.h"
#include "mopt/thread_pool.h"

namespace mopt::kernels::cpu {

using reference::Box;

namespace {
size_t align64(size_t v) { return (v + 63) & ~size_t{63}; }
}  // namespace

DetectionOutput::DetectionOutput(const DetectionOutputAttrs& attrs, int64_t max_rois)
    : attrs_(attrs), max_rois_(max_rois) {
  const size_t slots = static_cast<size_t>(max_rois) * (attrs.num_classes - 1);
  size_t off = 0;
  auto take = [&](size_t bytes) {
    const size_t at = off;
    off = align64(off + bytes);
    return at;
  };
  dense_box_ = take(sizeof(float) * 4 * slots);  // slot = r * (K - 1) + k - 1
  dense_score_ = take(sizeof(float) * slots);
  valid_ = take(slots);
  soa_ = take(sizeof(float) * 5 * slots);  // per class segment of max_rois: x1, y1, x2, y2, area
  index_ = take(sizeof(int32_t) * slots);  // per class: slots in score order
  sup_ = take(slots);
  keep_ = take(sizeof(int32_t) * slots);
  count_ = take(sizeof(int32_t) * attrs.num_classes);
  pairs_ = take(sizeof(int32_t) * slots);
  total_bytes_ = off;
}

int DetectionOutput::run(const float* proposals, const float* logits, const float* deltas,
                         int64_t num_rois, float* boxes, float* scores, int32_t* classes,
                         void* scratch, int num_threads) const {
  char* s = static_cast<char*>(scratch);
  const int K = attrs_.num_classes, T = K - 1;
  const BoxConvention conv = attrs_.convention;
  const bool legacy = reference::is_legacy(conv);
  const float off = legacy ? 1.f : 0.f;
  float* dbox = reinterpret_cast<float*>(s + dense_box_);
  float* dscore = reinterpret_cast<float*>(s + dense_score_);
  uint8_t* valid = reinterpret_cast<uint8_t*>(s + valid_);
  int32_t* kept_count = reinterpret_cast<int32_t*>(s + count_);

  parallel_for(num_rois, num_threads, [&](int64_t r) {
    const float* z = logits + r * K;
    float mx = z[0];
    for (int k = 1; k < K; ++k) mx = std::max(mx, z[k]);
    float sum = 0.f;
    for (int k = 0; k < K; ++k) sum += std::exp(z[k] - mx);
    const Box ref{proposals[r * 4], proposals[r * 4 + 1], proposals[r * 4 + 2],
                  proposals[r * 4 + 3]};
    for (int k = 1; k < K; ++k) {
      const int64_t slot = r * T + k - 1;
      valid[slot] = 0;
      const float score = std::exp(z[k] - mx) / sum;
      if (!(score > attrs_.score_threshold)) continue;
      Box b = reference::decode_box(conv, ref, deltas + (r * K + k) * 4, attrs_.box_weights.data(),
                                    attrs_.delta_clamp);
      b = reference::clip_box(conv, b, attrs_.image_h, attrs_.image_w);
      if (reference::box_is_nan(b)) continue;  // box_coding.h: NaN boxes are dropped
      if (!legacy && (b.x2 - b.x1 < 1e-2f || b.y2 - b.y1 < 1e-2f)) continue;
      dbox[slot * 4] = b.x1;
      dbox[slot * 4 + 1] = b.y1;
      dbox[slot * 4 + 2] = b.x2;
      dbox[slot * 4 + 3] = b.y2;
      dscore[slot] = score;
      valid[slot] = 1;
    }
  });
  // Per class: candidates in score order (ties: lower slot), then NMS.
  parallel_for_each_item(K - 1, num_threads, [&](int64_t k_index, int) {
    const int k = static_cast<int>(k_index) + 1;
    const size_t seg = static_cast<size_t>(k - 1) * max_rois_;
    int32_t* idx = reinterpret_cast<int32_t*>(s + index_) + seg;
    int n = 0;
    for (int64_t r = 0; r < num_rois; ++r)
      if (valid[r * T + k - 1]) idx[n++] = static_cast<int32_t>(r * T + k - 1);
    std::sort(idx, idx + n, [dscore](int32_t a, int32_t b) {
      return reference::score_before(dscore[a], a, dscore[b], b);
    });
    float* x1 = reinterpret_cast<float*>(s + soa_) + seg * 5;
    float *y1 = x1 + max_rois_, *x2 = y1 + max_rois_, *y2 = x2 + max_rois_, *area = y2 + max_rois_;
    for (int i = 0; i < n; ++i) {
      const float* b = dbox + static_cast<int64_t>(idx[i]) * 4;
      x1[i] = b[0];
      y1[i] = b[1];
      x2[i] = b[2];
      y2[i] = b[3];
      area[i] = (b[2] - b[0] + off) * (b[3] - b[1] + off);
    }
    kept_count[k] =
        nms_sorted({x1, y1, x2, y2, area}, n, off, attrs_.nms_iou, attrs_.nms_strict,
                   std::min(n, attrs_.max_detections), reinterpret_cast<uint8_t*>(s + sup_) + seg,
                   reinterpret_cast<int32_t*>(s + keep_) + seg);
  });

  int32_t* pairs = reinterpret_cast<int32_t*>(s + pairs_);
  int total = 0;
  for (int k = 1; k < K; ++k) {
    const size_t seg = static_cast<size_t>(k - 1) * max_rois_;
    const int32_t* idx = reinterpret_cast<const int32_t*>(s + index_) + seg;
    const int32_t* keep = reinterpret_cast<const int32_t*>(s + keep_) + seg;
    for (int i = 0; i < kept_count[k]; ++i) pairs[total++] = idx[keep[i]];
  }
  const int count = std::min(total, attrs_.max_detections);
  std::partial_sort(pairs, pairs + count, pairs + total, [dscore](int32_t a, int32_t b) {
    return reference::score_before(dscore[a], a, dscore[b], b);
  });
  for (int i = 0; i < count; ++i) {
    const int32_t slot = pairs[i];
    for (int f = 0; f < 4; ++f) boxes[i * 4 + f] = dbox[static_cast<int64_t>(slot) * 4 + f];
    scores[i] = dscore[slot];
    classes[i] = slot % T;  // = label - 1
  }
  return count;
}

}  // namespace mopt::kernels::cpu
