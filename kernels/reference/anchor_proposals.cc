#include "kernels/reference/anchor_proposals.h"

#include <algorithm>
#include <numeric>

#include "kernels/reference/box_coding.h"
#include "kernels/reference/nms.h"

namespace mopt::kernels::reference {

int anchor_proposals(const AnchorProposalsAttrs& attrs, const std::vector<ProposalLevel>& levels,
                     float* boxes, float* scores) {
  const int num_anchors = static_cast<int>(attrs.ratios.size());
  const float weights[4] = {1.f, 1.f, 1.f, 1.f};
  struct Candidate {
    Box box;
    float score;
    int64_t flat;  // index over all levels' anchors: the tie-break
  };
  std::vector<Candidate> all;
  int64_t level_offset = 0;
  for (size_t l = 0; l < levels.size(); ++l) {
    const ProposalLevel& lv = levels[l];
    const int stride = attrs.strides[l];
    const std::vector<Box> base =
        base_anchors(attrs.convention, stride, attrs.anchor_sizes[l], attrs.ratios);
    const int64_t n = static_cast<int64_t>(lv.height) * lv.width * num_anchors;
    std::vector<int64_t> order(n);
    std::iota(order.begin(), order.end(), 0);
    std::sort(order.begin(), order.end(), [&](int64_t a, int64_t b) {
      return score_before(lv.objectness[a], a, lv.objectness[b], b);
    });
    order.resize(std::min<int64_t>(n, attrs.pre_nms_top_k));

    std::vector<Box> cand;
    std::vector<float> cand_score;
    std::vector<int64_t> cand_index;
    for (int64_t idx : order) {
      const int64_t pos = idx / num_anchors;
      const int a = static_cast<int>(idx % num_anchors);
      const float sx = static_cast<float>((pos % lv.width) * stride);  // int64: no overflow
      const float sy = static_cast<float>((pos / lv.width) * stride);
      const Box anchor{base[a].x1 + sx, base[a].y1 + sy, base[a].x2 + sx, base[a].y2 + sy};
      Box b = decode_box(attrs.convention, anchor, lv.deltas + idx * 4, weights, attrs.delta_clamp);
      b = clip_box(attrs.convention, b, attrs.image_h, attrs.image_w);
      // Non-finite data (box_coding.h): a NaN box or a NaN logit is dropped.
      if (box_is_nan(b) || lv.objectness[idx] != lv.objectness[idx]) continue;
      // torchvision removes boxes smaller than 1e-3 (min_size); mmdet v1 (min_bbox_size = 0) keeps
      // all.
      if (!is_legacy(attrs.convention) && (b.x2 - b.x1 < 1e-3f || b.y2 - b.y1 < 1e-3f)) continue;
      cand.push_back(b);
      cand_score.push_back(sigmoid(lv.objectness[idx]));
      cand_index.push_back(level_offset + idx);
    }
    for (int k : nms(cand, attrs.convention, attrs.nms_iou, attrs.nms_strict, attrs.post_nms_top_k))
      all.push_back({cand[k], cand_score[k], cand_index[k]});
    level_offset += n;
  }
  std::sort(all.begin(), all.end(), [](const Candidate& a, const Candidate& b) {
    return score_before(a.score, a.flat, b.score, b.flat);
  });
  const int count = static_cast<int>(std::min<size_t>(all.size(), attrs.max_proposals));
  for (int i = 0; i < count; ++i) {
    boxes[i * 4 + 0] = all[i].box.x1;
    boxes[i * 4 + 1] = all[i].box.y1;
    boxes[i * 4 + 2] = all[i].box.x2;
    boxes[i * 4 + 3] = all[i].box.y2;
    scores[i] = all[i].score;
  }
  return count;
}

}  // namespace mopt::kernels::reference
