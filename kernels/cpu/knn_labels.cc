#include "kernels/cpu/knn_labels.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

#include "kernels/reference/knn_labels.h"
#include "mopt/thread_pool.h"

namespace mopt::kernels::cpu {

namespace {

constexpr int kMaxWindow = 15;  // validated by the caller (window <= 15, k <= window^2)

}  // namespace

void knn_labels(const float* range_image, const int32_t* labels, int height, int width,
                const int32_t* pixel_of_point, const float* point_range, int64_t n,
                const KnnParams& p, int32_t* point_label, int num_threads, KnnScratch* scratch) {
  const std::vector<float> w = reference::knn_inverse_gaussian(p.window, p.sigma);
  const int h = p.window / 2;
  const int k = std::min(p.k, p.window * p.window);
  KnnScratch local;
  KnnScratch& s = scratch ? *scratch : local;
  const size_t pixels = static_cast<size_t>(height) * width;
  s.lo.resize(pixels);
  s.hi.resize(pixels);
  s.row_lo.resize(pixels);
  s.row_hi.resize(pixels);
  // Per pixel, over its window: the smallest label (void, -1, as unsigned never lowers it) and the
  // largest (-1 when all void). A pixel without a return counts as void: it is never a neighbour.
  // Columns wrap at the azimuth seam; rows are clipped.
  parallel_for(height, num_threads, [&](int64_t r_index) {
    const int r = static_cast<int>(r_index);
    const float* rr = range_image + static_cast<int64_t>(r) * width;
    const int32_t* ll = labels + static_cast<int64_t>(r) * width;
    uint32_t* lo = s.row_lo.data() + static_cast<size_t>(r) * width;
    int32_t* hi = s.row_hi.data() + static_cast<size_t>(r) * width;
    for (int c = 0; c < width; ++c) {
      uint32_t l = 0xFFFFFFFFu;
      int32_t u = -1;
      for (int dx = -h; dx <= h; ++dx) {
        int x = c + dx;
        x = x < 0 ? x + width : (x >= width ? x - width : x);
        const int32_t label = rr[x] > 0 ? ll[x] : -1;
        l = std::min(l, static_cast<uint32_t>(label));
        u = std::max(u, label);
      }
      lo[c] = l;
      hi[c] = u;
    }
  });
  parallel_for(height, num_threads, [&](int64_t r_index) {
    const int r = static_cast<int>(r_index);
    uint32_t* lo = s.lo.data() + static_cast<size_t>(r) * width;
    int32_t* hi = s.hi.data() + static_cast<size_t>(r) * width;
    std::fill(lo, lo + width, 0xFFFFFFFFu);
    std::fill(hi, hi + width, -1);
    for (int y = std::max(0, r - h); y <= std::min(height - 1, r + h); ++y) {
      const uint32_t* rl = s.row_lo.data() + static_cast<size_t>(y) * width;
      const int32_t* rh = s.row_hi.data() + static_cast<size_t>(y) * width;
      for (int c = 0; c < width; ++c) {
        lo[c] = std::min(lo[c], rl[c]);
        hi[c] = std::max(hi[c], rh[c]);
      }
    }
  });
  parallel_for(n, num_threads, [&](int64_t i) {
    const int32_t px = pixel_of_point[i];
    if (px < 0) {
      point_label[i] = -1;
      return;
    }
    // Inside a segment every neighbour with a return has the same label: whichever of them vote,
    // or the nearest if none does, it is that label.
    const int32_t hi = s.hi[px];
    if (hi < 0 || static_cast<int32_t>(s.lo[px]) == hi) {
      point_label[i] = hi;
      return;
    }
    const int row = px / width, col = px % width;
    const float ri = point_range[i];
    int cols[kMaxWindow];
    for (int dx = -h; dx <= h; ++dx) {
      const int c = col + dx;
      cols[dx + h] = c < 0 ? c + width : (c >= width ? c - width : c);
    }
    // Keys (distance bits << 8 | window index): distances are >= 0, so their bits order as the
    // floats do, and equal distances fall back to the window index, the reference's order. Only
    // neighbours within the cutoff can vote, and they rank before every other: the votes are the
    // k smallest near keys (void ones hold their rank without voting), kept sorted by insertion
    // while scanning. The others matter only for the no-vote fallback.
    uint64_t near_key[kMaxWindow * kMaxWindow];
    int32_t near_lab[kMaxWindow * kMaxWindow];
    int m = 0;
    uint64_t nearest = ~uint64_t{0};  // nearest neighbour with a label, for the fallback
    int32_t nearest_label = -1;
    for (int r = std::max(0, row - h); r <= std::min(height - 1, row + h); ++r) {
      const float* rr = range_image + static_cast<int64_t>(r) * width;
      const int32_t* ll = labels + static_cast<int64_t>(r) * width;
      const int jrow = (r - row + h) * p.window;
      for (int x = 0; x < p.window; ++x) {
        const float rn = rr[cols[x]];
        if (!(rn > 0)) continue;  // no return: never a neighbour
        const float d = std::fabs(rn - ri) * w[jrow + x];
        const int32_t label = ll[cols[x]];
        uint32_t bits;
        std::memcpy(&bits, &d, 4);
        const uint64_t key = (uint64_t{bits} << 8) | static_cast<uint64_t>(jrow + x);
        if (label >= 0 && key < nearest) nearest = key, nearest_label = label;
        if (!(d <= p.cutoff) || (m == k && key >= near_key[k - 1])) continue;
        int at = m < k ? m++ : k - 1;
        for (; at > 0 && near_key[at - 1] > key; --at) {
          near_key[at] = near_key[at - 1];
          near_lab[at] = near_lab[at - 1];
        }
        near_key[at] = key;
        near_lab[at] = label;
      }
    }
    // Most votes; on a tie the label with the smaller first (nearest) key.
    int32_t best = -1;
    int best_count = 0;
    uint64_t best_key = ~uint64_t{0};
    for (int a = 0; a < m; ++a) {
      const int32_t label = near_lab[a];
      if (label < 0) continue;
      int count = 0;
      uint64_t first = ~uint64_t{0};
      for (int b = 0; b < m; ++b)
        if (near_lab[b] == label) ++count, first = std::min(first, near_key[b]);
      if (count > best_count || (count == best_count && first < best_key))
        best = label, best_count = count, best_key = first;
    }
    point_label[i] = best >= 0 ? best : nearest_label;
  });
}

}  // namespace mopt::kernels::cpu
