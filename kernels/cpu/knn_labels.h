// Fast kNN back-projection (same result as kernels/reference/knn_labels for every point): points
// in parallel, the window's weights computed once, the k nearest kept by insertion in small
// arrays. Portable.
#pragma once

#include <cstdint>

#include "kernels/lidar_params.h"

namespace mopt::kernels::cpu {

void knn_labels(const float* range_image, const int32_t* labels, int height, int width,
                const int32_t* pixel_of_point, const float* point_range, int64_t n,
                const KnnParams& p, int32_t* point_label, int num_threads);

}  // namespace mopt::kernels::cpu
