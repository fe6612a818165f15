// Atomic output files. Every file goes through util::write_file_atomic (unique temporary, fsync,
// rename), so a reader never sees half a file.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "util/atomic_file.h"

namespace mopt::io {

// util::write_file_atomic (the one implementation; its rules for symlinks and devices apply).
inline void write_file_atomic(const std::string& path, const std::string& bytes) {
  util::write_file_atomic(path, bytes);
}
// Encodes with cv::imencode (by the extension of `path`) and writes atomically.
void write_image_atomic(const std::string& path, const cv::Mat& image,
                        const std::vector<int>& params = {});
// Throws mopt::Error when `dir` cannot be created or a file cannot be written in it.
void check_writable_dir(const std::string& dir);

}  // namespace mopt::io
