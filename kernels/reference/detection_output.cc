#include "kernels/reference/detection_output.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "kernels/reference/box_coding.h"
#include "kernels/reference/nms.h"

namespace mopt::kernels::reference {

int detection_output(const DetectionOutputAttrs& attrs, const float* proposals, const float* logits,
                     const float* deltas, int64_t num_rois, float* boxes, float* scores,
                     int32_t* classes) {
  const int K = attrs.num_classes;
  struct Candidate {
    Box box;
    float score;
    int label;
    int64_t index;  // r * (K - 1) + (label - 1): torchvision's flattening, the tie-break
  };
  std::vector<std::vector<Candidate>> per_class(K);
  std::vector<float> prob(K);
  for (int64_t r = 0; r < num_rois; ++r) {
    const float* z = logits + r * K;
    float mx = z[0];
    for (int k = 1; k < K; ++k) mx = std::max(mx, z[k]);
    float sum = 0.f;
    for (int k = 0; k < K; ++k) sum += prob[k] = std::exp(z[k] - mx);
    const Box ref{proposals[r * 4], proposals[r * 4 + 1], proposals[r * 4 + 2],
                  proposals[r * 4 + 3]};
    for (int k = 1; k < K; ++k) {
      const float score = prob[k] / sum;
      if (!(score > attrs.score_threshold)) continue;
      Box b = decode_box(attrs.convention, ref, deltas + (r * K + k) * 4, attrs.box_weights.data(),
                         attrs.delta_clamp);
      b = clip_box(attrs.convention, b, attrs.image_h, attrs.image_w);
      // Non-finite data (box_coding.h): a NaN box is dropped (a NaN score failed the threshold).
      if (box_is_nan(b)) continue;
      // torchvision drops boxes smaller than 1e-2; mmdet v1 keeps them.
      if (!is_legacy(attrs.convention) && (b.x2 - b.x1 < 1e-2f || b.y2 - b.y1 < 1e-2f)) continue;
      per_class[k].push_back({b, score, k, r * (K - 1) + (k - 1)});
    }
  }
  std::vector<Candidate> kept;
  for (int k = 1; k < K; ++k) {
    auto& c = per_class[k];
    std::sort(c.begin(), c.end(), [](const Candidate& a, const Candidate& b) {
      return score_before(a.score, a.index, b.score, b.index);
    });
    std::vector<Box> bx;
    for (const auto& cand : c) bx.push_back(cand.box);
    for (int i :
         nms(bx, attrs.convention, attrs.nms_iou, attrs.nms_strict, static_cast<int>(bx.size())))
      kept.push_back(c[i]);
  }
  std::sort(kept.begin(), kept.end(), [](const Candidate& a, const Candidate& b) {
    return score_before(a.score, a.index, b.score, b.index);
  });
  const int count = static_cast<int>(std::min<size_t>(kept.size(), attrs.max_detections));
  for (int i = 0; i < count; ++i) {
    boxes[i * 4 + 0] = kept[i].box.x1;
    boxes[i * 4 + 1] = kept[i].box.y1;
    boxes[i * 4 + 2] = kept[i].box.x2;
    boxes[i * 4 + 3] = kept[i].box.y2;
    scores[i] = kept[i].score;
    classes[i] = kept[i].label - 1;
  }
  return count;
}

}  // namespace mopt::kernels::reference
