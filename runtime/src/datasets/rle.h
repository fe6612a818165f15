// COCO compressed RLE (pycocotools' rleToString / rleFrString), as used by KITTI-MOTS txt files.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace mopt::datasets {

// Run lengths in column-major (Fortran) order, starting with a run of zeros.
std::vector<uint32_t> rle_counts(const cv::Mat& mask);  // CV_8UC1, non-zero = inside
cv::Mat rle_mask(const std::vector<uint32_t>& counts, int height, int width,
                 const std::string& where);

// The compressed string form. decode throws mopt::Error (naming `where`) on bad characters, a
// truncated string, negative runs or a total that is not height*width.
std::string rle_encode(const cv::Mat& mask);
cv::Mat rle_decode(const std::string& s, int height, int width, const std::string& where);
std::string rle_counts_to_string(const std::vector<uint32_t>& counts);
std::vector<int64_t> rle_string_to_counts(const std::string& s, const std::string& where);

}  // namespace mopt::datasets
