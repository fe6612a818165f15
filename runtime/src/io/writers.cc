#include "io/writers.h"

#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "mopt/error.h"
#include "util/atomic_file.h"

namespace fs = std::filesystem;

namespace mopt::io {

void write_image_atomic(const std::string& path, const cv::Mat& image,
                        const std::vector<int>& params) {
  std::vector<uchar> buf;
  const std::string ext = fs::path(path).extension().string();
  bool ok = false;
  try {
    ok = cv::imencode(ext, image, buf, params);
  } catch (const cv::Exception& e) {
    throw Error(path + ": cannot encode the image: " + e.what());
  }
  if (!ok) throw Error(path + ": cannot encode the image as " + ext);
  util::write_file_atomic(path, buf.data(), buf.size());
}

void check_writable_dir(const std::string& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec || !fs::is_directory(dir))
    throw Error(dir + ": cannot create the output folder" + (ec ? ": " + ec.message() : ""));
  // Per process: concurrent runs into one folder must not remove each other's probe.
  const std::string probe =
      (fs::path(dir) / (".mopt_write_test." + std::to_string(::getpid()) + ".tmp")).string();
  {
    std::ofstream out(probe, std::ios::binary | std::ios::trunc);
    out << "x";
    out.flush();
    if (!out) throw Error(dir + ": the output folder is not writable");
  }
  std::remove(probe.c_str());
}

}  // namespace mopt::io
