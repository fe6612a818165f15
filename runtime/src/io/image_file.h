// Reading image files defensively (`mopt run` inputs, `mopt eval` label PNGs): the size in the
// header is checked against a limit before OpenCV allocates anything (a 30-byte PNG may claim
// 100000 x 100000 pixels), truncated PNGs and JPEGs and JPEGs with corrupt data are errors
// instead of silently half-grey frames, and OpenCV's exceptions become mopt::Error naming the file.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <string>

namespace mopt::io {

// The largest image mopt reads: 16384 pixels a side and 2^26 pixels (64 Mpx, e.g. 8192 x 8192) in
// all. A frame of that size already takes 192 MB as BGR, plus the class and track maps.
constexpr int64_t kMaxImageSide = 16384;
constexpr int64_t kMaxImagePixels = int64_t{1} << 26;

// Throws mopt::Error "<what>: image size WxH exceeds ..." when out of bounds (or not positive).
void check_image_size(int64_t width, int64_t height, const std::string& what);

struct ImageHeader {
  // "PNG", "JPEG", "BMP", "PNM", "TIFF", "WebP" or "" (others: OpenCV's checks)
  std::string format;
  int64_t width = -1, height = -1;  // -1 where the format is not parsed here
};

// Reads the header of a PNG, JPEG, BMP, PNM, TIFF or WebP (by its signature, not its extension),
// checks the size and, for PNG and JPEG, that the file ends with its IEND chunk / EOI marker.
// Throws mopt::Error "<path>: cannot read the image: ..." naming the problem.
ImageHeader probe_image(const std::string& path);

// probe_image, then (JPEG) a check that the entropy-coded data decodes without libjpeg warnings,
// then cv::imread(path, flags); a cv::Exception or an empty result is a mopt::Error
// "<path>: cannot read the image: ...". The decoded size is checked too (formats not probed).
cv::Mat read_image(const std::string& path, int flags);

}  // namespace mopt::io
