#include "kernels/reference/knn_labels.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <utility>

namespace mopt::kernels::reference {

std::vector<float> knn_inverse_gaussian(int window, float sigma) {
  const int h = window / 2;
  std::vector<double> g(static_cast<size_t>(window) * window);
  double sum = 0;
  for (int dy = -h; dy <= h; ++dy)
    for (int dx = -h; dx <= h; ++dx) {
      const double v = std::exp(-(dx * dx + dy * dy) / (2.0 * sigma * sigma));
      g[(dy + h) * window + (dx + h)] = v;
      sum += v;
    }
  std::vector<float> w(g.size());
  for (size_t j = 0; j < g.size(); ++j) w[j] = static_cast<float>(1.0 - g[j] / sum);
  return w;
}

void knn_labels(const float* range_image, const int32_t* labels, int height, int width,
                const int32_t* pixel_of_point, const float* point_range, int64_t n,
                const KnnParams& p, int32_t* point_label) {
  const std::vector<float> w = knn_inverse_gaussian(p.window, p.sigma);
  const int h = p.window / 2;
  const float inf = std::numeric_limits<float>::infinity();
  for (int64_t i = 0; i < n; ++i) {
    const int32_t px = pixel_of_point[i];
    if (px < 0) {
      point_label[i] = -1;
      continue;
    }
    const int row = px / width, col = px % width;
    std::vector<std::pair<float, int>> cand;  // (distance, window index)
    std::vector<int32_t> cand_label;
    for (int dy = -h; dy <= h; ++dy)
      for (int dx = -h; dx <= h; ++dx) {
        const int j = (dy + h) * p.window + (dx + h);
        const int r = row + dy;
        const int c = ((col + dx) % width + width) % width;
        float d = inf;
        int32_t label = -1;
        if (r >= 0 && r < height) {
          const float rn = range_image[r * width + c];
          label = labels[r * width + c];
          if (rn > 0) d = std::fabs(rn - point_range[i]) * w[j];
        }
        cand.push_back({d, j});
        cand_label.push_back(label);
      }
    std::vector<std::pair<float, int>> sorted = cand;
    std::sort(sorted.begin(), sorted.end());
    std::map<int32_t, std::pair<int, int>> votes;  // label -> (count, rank of its first vote)
    const int k = std::min<int>(p.k, static_cast<int>(sorted.size()));
    for (int rank = 0; rank < k; ++rank) {
      const auto [d, j] = sorted[rank];
      const int32_t label = cand_label[j];
      if (!(d <= p.cutoff) || label < 0) continue;
      auto it = votes.find(label);
      if (it == votes.end())
        votes[label] = {1, rank};
      else
        ++it->second.first;
    }
    int32_t best = -1;
    int best_count = 0, best_rank = 0;
    for (const auto& [label, v] : votes)
      if (v.first > best_count || (v.first == best_count && v.second < best_rank))
        best = label, best_count = v.first, best_rank = v.second;
    if (best < 0)
      for (const auto& [d, j] : sorted)
        if (d < inf && cand_label[j] >= 0) {
          best = cand_label[j];
          break;
        }
    point_label[i] = best;
  }
}

}  // namespace mopt::kernels::reference
