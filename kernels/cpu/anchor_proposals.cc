#include "kernels/cpu/anchor_proposals.h"

#include <algorithm>
#include <numeric>

#include "kernels/cpu/nms.h"
#include "mopt/thread_pool.h"

namespace mopt::kernels::cpu {

using reference::Box;

namespace {
size_t align64(size_t v) { return (v + 63) & ~size_t{63}; }
}  // namespace

AnchorProposals::AnchorProposals(const AnchorProposalsAttrs& attrs,
                                 const std::vector<std::pair<int, int>>& level_hw)
    : attrs_(attrs) {
  const int A = static_cast<int>(attrs.ratios.size());
  cap_ = std::min(attrs.post_nms_top_k, attrs.max_proposals);
  size_t off = 0;
  for (size_t l = 0; l < level_hw.size(); ++l) {
    base_.push_back(reference::base_anchors(attrs.convention, attrs.strides[l],
                                            attrs.anchor_sizes[l], attrs.ratios));
    Level lv{};
    lv.h = level_hw[l].first;
    lv.w = level_hw[l].second;
    lv.n = lv.h * lv.w * A;
    lv.k = std::min(attrs.pre_nms_top_k, lv.n);
    lv.order = off;
    off = align64(off + sizeof(int32_t) * lv.n);
    lv.box = off;  // x1, y1, x2, y2, area, score: k floats each; then k int32 flat indices
    off = align64(off + sizeof(float) * 7 * lv.k);
    lv.sup = off;
    off = align64(off + lv.k);
    lv.keep = off;
    off = align64(off + sizeof(int32_t) * lv.k);
    levels_.push_back(lv);
  }
  merge_ = off;  // (level, position) pairs of every kept box
  off = align64(off + sizeof(int32_t) * 2 * cap_ * levels_.size() + 4 * levels_.size());
  total_bytes_ = off;
}

int AnchorProposals::run(const float* const* objectness, const float* const* deltas,
                         size_t num_levels, float* boxes, float* scores, void* scratch,
                         int num_threads) const {
  char* s = static_cast<char*>(scratch);
  const int L = static_cast<int>(std::min(num_levels, levels_.size()));
  const int A = static_cast<int>(attrs_.ratios.size());
  const BoxConvention conv = attrs_.convention;
  const bool legacy = reference::is_legacy(conv);
  const float off = legacy ? 1.f : 0.f;
  const float weights[4] = {1.f, 1.f, 1.f, 1.f};
  int32_t* kept_count = reinterpret_cast<int32_t*>(s + merge_);
  int64_t level_offset[16] = {};
  for (int l = 1; l < L && l < 16; ++l) level_offset[l] = level_offset[l - 1] + levels_[l - 1].n;

  parallel_for_each_item(L, num_threads, [&](int64_t l_index, int) {
    const int l = static_cast<int>(l_index);
    const Level& lv = levels_[l];
    const float* logit = objectness[l];
    int32_t* order = reinterpret_cast<int32_t*>(s + lv.order);
    std::iota(order, order + lv.n, 0);
    auto before = [logit](int32_t a, int32_t b) {
      return reference::score_before(logit[a], a, logit[b], b);
    };
    if (lv.k < lv.n) std::nth_element(order, order + lv.k, order + lv.n, before);
    std::sort(order, order + lv.k, before);

    float* x1 = reinterpret_cast<float*>(s + lv.box);
    float *y1 = x1 + lv.k, *x2 = y1 + lv.k, *y2 = x2 + lv.k, *area = y2 + lv.k,
          *score = area + lv.k;
    int32_t* flat = reinterpret_cast<int32_t*>(score + lv.k);
    const int stride = attrs_.strides[l];
    int m = 0;
    for (int i = 0; i < lv.k; ++i) {
      const int idx = order[i];
      const int pos = idx / A, a = idx % A;
      // int64: (x * stride) overflowed int for strides near 2^31 (now also bounded at load).
      const float sx = static_cast<float>(static_cast<int64_t>(pos % lv.w) * stride);
      const float sy = static_cast<float>(static_cast<int64_t>(pos / lv.w) * stride);
      const Box& base = base_[l][a];
      const Box anchor{base.x1 + sx, base.y1 + sy, base.x2 + sx, base.y2 + sy};
      Box b = reference::decode_box(conv, anchor, deltas[l] + static_cast<int64_t>(idx) * 4,
                                    weights, attrs_.delta_clamp);
      b = reference::clip_box(conv, b, attrs_.image_h, attrs_.image_w);
      // Non-finite data (box_coding.h): a NaN box or a NaN logit is dropped.
      if (reference::box_is_nan(b) || logit[idx] != logit[idx]) continue;
      if (!legacy && (b.x2 - b.x1 < 1e-3f || b.y2 - b.y1 < 1e-3f)) continue;
      x1[m] = b.x1;
      y1[m] = b.y1;
      x2[m] = b.x2;
      y2[m] = b.y2;
      area[m] = (b.x2 - b.x1 + off) * (b.y2 - b.y1 + off);
      score[m] = reference::sigmoid(logit[idx]);
      flat[m] = idx;
      ++m;
    }
    kept_count[l] =
        nms_sorted({x1, y1, x2, y2, area}, m, off, attrs_.nms_iou, attrs_.nms_strict, cap_,
                   reinterpret_cast<uint8_t*>(s + lv.sup), reinterpret_cast<int32_t*>(s + lv.keep));
  });

  // Merge: (level, position-in-level) of every kept box, ranked by score then flat index.
  int32_t* pairs = kept_count + L;
  int total = 0;
  for (int l = 0; l < L; ++l) {
    const int32_t* keep = reinterpret_cast<const int32_t*>(s + levels_[l].keep);
    for (int i = 0; i < kept_count[l]; ++i) {
      pairs[2 * total] = l;
      pairs[2 * total + 1] = keep[i];
      ++total;
    }
  }
  auto field = [&](int l, int f) {
    return reinterpret_cast<const float*>(s + levels_[l].box) + f * levels_[l].k;
  };
  struct Pair {
    int32_t l, i;
  };
  Pair* p = reinterpret_cast<Pair*>(pairs);
  const int count = std::min(total, attrs_.max_proposals);
  auto rank = [&](const Pair& a, const Pair& b) {
    const int64_t fa = level_offset[a.l] + reinterpret_cast<const int32_t*>(field(a.l, 6))[a.i];
    const int64_t fb = level_offset[b.l] + reinterpret_cast<const int32_t*>(field(b.l, 6))[b.i];
    return reference::score_before(field(a.l, 5)[a.i], fa, field(b.l, 5)[b.i], fb);
  };
  std::partial_sort(p, p + count, p + total, rank);
  for (int i = 0; i < count; ++i) {
    for (int f = 0; f < 4; ++f) boxes[i * 4 + f] = field(p[i].l, f)[p[i].i];
    scores[i] = field(p[i].l, 5)[p[i].i];
  }
  return count;
}

}  // namespace mopt::kernels::cpu
