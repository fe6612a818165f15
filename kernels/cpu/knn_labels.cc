#include "kernels/cpu/knn_labels.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "kernels/reference/knn_labels.h"

namespace mopt::kernels::cpu {

namespace {

constexpr int kMaxWindow = 15;  // validated by the caller (window <= 15, k <= window^2)

}  // namespace

void knn_labels(const float* range_image, const int32_t* labels, int height, int width,
                const int32_t* pixel_of_point, const float* point_range, int64_t n,
                const KnnParams& p, int32_t* point_label, int num_threads) {
  const std::vector<float> w = reference::knn_inverse_gaussian(p.window, p.sigma);
  const int h = p.window / 2;
  const int k = std::min(p.k, p.window * p.window);
  const float inf = std::numeric_limits<float>::infinity();
#pragma omp parallel for num_threads(num_threads) schedule(static)
  for (int64_t i = 0; i < n; ++i) {
    const int32_t px = pixel_of_point[i];
    if (px < 0) {
      point_label[i] = -1;
      continue;
    }
    const int row = px / width, col = px % width;
    const float ri = point_range[i];
    // The k smallest (distance, window index) so far, ascending; a later equal distance goes
    // after the earlier ones, which is the reference's (distance, index) order.
    float best_d[kMaxWindow * kMaxWindow];
    int32_t best_label[kMaxWindow * kMaxWindow];
    int kept = 0;
    float nearest_d = inf;  // nearest non-void neighbour, for the no-vote fallback
    int32_t nearest_label = -1;
    for (int dy = -h; dy <= h; ++dy) {
      const int r = row + dy;
      const bool inside = r >= 0 && r < height;
      for (int dx = -h; dx <= h; ++dx) {
        const int j = (dy + h) * p.window + (dx + h);
        float d = inf;
        int32_t label = -1;
        if (inside) {
          int c = col + dx;
          c = c < 0 ? c + width : (c >= width ? c - width : c);
          const float rn = range_image[r * width + c];
          label = labels[r * width + c];
          if (rn > 0) d = std::fabs(rn - ri) * w[j];
        }
        if (label >= 0 && d < nearest_d) nearest_d = d, nearest_label = label;
        if (kept == k && !(d < best_d[k - 1])) continue;
        int pos = kept < k ? kept++ : k - 1;
        while (pos > 0 && d < best_d[pos - 1]) {
          best_d[pos] = best_d[pos - 1];
          best_label[pos] = best_label[pos - 1];
          --pos;
        }
        best_d[pos] = d;
        best_label[pos] = label;
      }
    }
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
