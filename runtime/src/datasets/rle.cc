#include "datasets/rle.h"

#include "mopt/error.h"

namespace mopt::datasets {

std::vector<uint32_t> rle_counts(const cv::Mat& mask) {
  if (mask.type() != CV_8UC1) throw Error("rle: mask must be 8-bit single-channel");
  std::vector<uint32_t> counts;
  uint8_t cur = 0;
  uint32_t run = 0;
  for (int x = 0; x < mask.cols; ++x)
    for (int y = 0; y < mask.rows; ++y) {
      const uint8_t v = mask.at<uint8_t>(y, x) ? 1 : 0;
      if (v != cur) {
        counts.push_back(run);
        run = 0;
        cur = v;
      }
      ++run;
    }
  counts.push_back(run);
  return counts;
}

cv::Mat rle_mask(const std::vector<uint32_t>& counts, int height, int width,
                 const std::string& where) {
  cv::Mat m(height, width, CV_8UC1, cv::Scalar(0));
  const int64_t total = static_cast<int64_t>(height) * width;
  int64_t pos = 0;
  uint8_t v = 0;
  for (uint32_t c : counts) {
    if (pos + c > total)
      throw Error(where + ": RLE runs add up to more than " + std::to_string(height) + "x" +
                  std::to_string(width) + " pixels");
    if (v)
      for (int64_t i = pos; i < pos + c; ++i)
        m.at<uint8_t>(static_cast<int>(i % height), static_cast<int>(i / height)) = 1;
    pos += c;
    v ^= 1;
  }
  if (pos != total)
    throw Error(where + ": RLE runs add up to " + std::to_string(pos) + " pixels, expected " +
                std::to_string(total));
  return m;
}

std::string rle_counts_to_string(const std::vector<uint32_t>& counts) {
  std::string s;
  for (size_t i = 0; i < counts.size(); ++i) {
    // Counts after the second are stored as differences to the count two before.
    int64_t x = counts[i];
    if (i > 2) x -= counts[i - 2];
    bool more = true;
    while (more) {
      int64_t c = x & 0x1f;
      x >>= 5;  // arithmetic shift, as in pycocotools
      more = (c & 0x10) ? x != -1 : x != 0;
      if (more) c |= 0x20;
      s.push_back(static_cast<char>(c + 48));
    }
  }
  return s;
}

std::vector<int64_t> rle_string_to_counts(const std::string& s, const std::string& where) {
  std::vector<int64_t> counts;
  size_t p = 0;
  while (p < s.size()) {
    int64_t x = 0;
    int k = 0;
    bool more = true;
    while (more) {
      if (p >= s.size()) throw Error(where + ": RLE string ends inside a number");
      const int c = static_cast<unsigned char>(s[p]) - 48;
      if (c < 0 || c > 63)
        throw Error(where + ": bad character '" + std::string(1, s[p]) + "' in RLE string at " +
                    std::to_string(p));
      if (k >= 12) throw Error(where + ": RLE number too long at " + std::to_string(p));
      x |= static_cast<int64_t>(c & 0x1f) << (5 * k);
      more = c & 0x20;
      ++p;
      ++k;
      if (!more && (c & 0x10)) x |= static_cast<int64_t>(-1) * (int64_t{1} << (5 * k));
    }
    if (counts.size() > 2) x += counts[counts.size() - 2];
    if (x < 0) throw Error(where + ": negative run in RLE string");
    counts.push_back(x);
  }
  return counts;
}

std::string rle_encode(const cv::Mat& mask) { return rle_counts_to_string(rle_counts(mask)); }

cv::Mat rle_decode(const std::string& s, int height, int width, const std::string& where) {
  if (height <= 0 || width <= 0) throw Error(where + ": bad RLE image size");
  const auto c64 = rle_string_to_counts(s, where);
  std::vector<uint32_t> counts;
  counts.reserve(c64.size());
  const int64_t total = static_cast<int64_t>(height) * width;
  for (int64_t c : c64) {
    if (c > total)
      throw Error(where + ": RLE run of " + std::to_string(c) + " exceeds the image size");
    counts.push_back(static_cast<uint32_t>(c));
  }
  return rle_mask(counts, height, width, where);
}

}  // namespace mopt::datasets
