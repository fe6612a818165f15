#include "kernels/cpu/knn_labels.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

#include "kernels/reference/knn_labels.h"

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
  const float inf = std::numeric_limits<float>::infinity();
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
#pragma omp parallel for num_threads(num_threads) schedule(static)
  for (int r = 0; r < height; ++r) {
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
  }
#pragma omp parallel for num_threads(num_threads) schedule(static)
  for (int r = 0; r < height; ++r) {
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
  }
#pragma omp parallel for num_threads(num_threads) schedule(static)
  for (int64_t i = 0; i < n; ++i) {
    const int32_t px = pixel_of_point[i];
    if (px < 0) {
      point_label[i] = -1;
      continue;
    }
    // Inside a segment every neighbour with a return has the same label: whichever of them vote,
    // or the nearest if none does, it is that label.
    const int32_t hi = s.hi[px];
    if (hi < 0 || static_cast<int32_t>(s.lo[px]) == hi) {
      point_label[i] = hi;
      continue;
    }
    const int row = px / width, col = px % width;
    const float ri = point_range[i];
    int cols[kMaxWindow];
    for (int dx = -h; dx <= h; ++dx) {
      const int c = col + dx;
      cols[dx + h] = c < 0 ? c + width : (c >= width ? c - width : c);
    }
    // Keys (distance bits << 8 | window index): distances are >= 0, so their bits order as the
    // floats do, and equal distances fall back to the window index, the reference's order. The
    // k smallest are taken by k branch-free minimum passes.
    const int size = p.window * p.window;
    uint64_t key[kMaxWindow * kMaxWindow];
    int32_t lab[kMaxWindow * kMaxWindow];
    uint64_t nearest = ~uint64_t{0};  // nearest neighbour with a label, for the no-vote fallback
    for (int dy = -h; dy <= h; ++dy) {
      const int r = row + dy;
      const bool inside = r >= 0 && r < height;
      for (int dx = -h; dx <= h; ++dx) {
        const int j = (dy + h) * p.window + (dx + h);
        float d = inf;
        int32_t label = -1;
        if (inside) {
          const float rn = range_image[r * width + cols[dx + h]];
          if (rn > 0) {
            d = std::fabs(rn - ri) * w[j];
            label = labels[r * width + cols[dx + h]];
          }
        }
        uint32_t bits;
        std::memcpy(&bits, &d, 4);
        key[j] = (uint64_t{bits} << 8) | static_cast<uint64_t>(j);
        lab[j] = label;
        if (label >= 0) nearest = std::min(nearest, key[j]);
      }
    }
    float best_d[kMaxWindow * kMaxWindow];
    int32_t best_label[kMaxWindow * kMaxWindow];
    for (int a = 0; a < k; ++a) {
      uint64_t m = key[0];
      for (int j = 1; j < size; ++j) m = std::min(m, key[j]);
      const int j = static_cast<int>(m & 0xFF);
      const uint32_t bits = static_cast<uint32_t>(m >> 8);
      std::memcpy(&best_d[a], &bits, 4);
      best_label[a] = lab[j];
      key[j] = ~uint64_t{0};
    }
    const int kept = k;
    const int32_t nearest_label = nearest == ~uint64_t{0} ? -1 : lab[nearest & 0xFF];
    int32_t best = -1;
    int best_count = 0;
    for (int a = 0; a < kept; ++a) {
      const int32_t label = best_label[a];
      if (!(best_d[a] <= p.cutoff) || label < 0) continue;
      bool seen = false;  // counted already at its first (nearest) rank
      for (int b = 0; b < a && !seen; ++b) seen = best_label[b] == label && best_d[b] <= p.cutoff;
      if (seen) continue;
      int count = 1;
      for (int b = a + 1; b < kept; ++b) count += best_label[b] == label && best_d[b] <= p.cutoff;
      if (count > best_count) best = label, best_count = count;
    }
    point_label[i] = best >= 0 ? best : nearest_label;
  }
}

}  // namespace mopt::kernels::cpu
