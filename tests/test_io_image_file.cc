// Hostile image inputs: a header that claims a huge size is refused before anything is decoded,
// truncated PNGs and JPEGs are errors, and `mopt run`'s frame source turns each into the frame's
// error (so --on-error decides) instead of an exception or a silent half-grey frame.
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "io/frame_source.h"
#include "io/image_file.h"
#include "mopt/error.h"

namespace fs = std::filesystem;
using namespace mopt;

namespace {

fs::path fresh_dir(const std::string& name) {
  const fs::path d = fs::path(MOPT_BINARY_DIR) / "test_io_image_file" / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

void write_bytes(const fs::path& p, const std::vector<unsigned char>& b) {
  std::ofstream(p, std::ios::binary)
      .write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
}

void put32(std::vector<unsigned char>& v, uint32_t x) {
  for (int s = 24; s >= 0; s -= 8) v.push_back(static_cast<unsigned char>(x >> s));
}

// A well-formed PNG header (signature, IHDR, an empty IDAT, IEND) that claims w x h RGB pixels.
std::vector<unsigned char> png_claiming(uint32_t w, uint32_t h) {
  std::vector<unsigned char> v{137, 80, 78, 71, 13, 10, 26, 10};
  put32(v, 13);
  for (char c : std::string("IHDR")) v.push_back(static_cast<unsigned char>(c));
  put32(v, w);
  put32(v, h);
  for (unsigned char c : {8, 2, 0, 0, 0}) v.push_back(c);
  put32(v, 0);  // CRC (not checked by the probe; libpng would reject it, but it is never reached)
  put32(v, 0);
  for (char c : std::string("IDAT")) v.push_back(static_cast<unsigned char>(c));
  put32(v, 0);
  put32(v, 0);
  for (char c : std::string("IEND")) v.push_back(static_cast<unsigned char>(c));
  for (unsigned char c : {0xAE, 0x42, 0x60, 0x82}) v.push_back(c);
  return v;
}

std::vector<unsigned char> encoded(const std::string& ext) {
  cv::Mat img(48, 64, CV_8UC3);
  cv::randu(img, 0, 255);
  std::vector<unsigned char> buf;
  REQUIRE(cv::imencode(ext, img, buf));
  return buf;
}

}  // namespace

TEST_CASE("a PNG header that claims 100000x100000 is refused before decoding, naming the file") {
  const fs::path d = fresh_dir("huge");
  const fs::path p = d / "huge.png";
  write_bytes(p, png_claiming(100000, 100000));
  CHECK_THROWS_WITH(
      io::read_image(p.string(), cv::IMREAD_COLOR),
      Catch::Contains("huge.png") && Catch::Contains("100000x100000") && Catch::Contains("limit"));
  // Just inside the limits the header passes (and the broken data is then a decode error).
  write_bytes(p, png_claiming(8192, 8192));
  CHECK(io::probe_image(p.string()).width == 8192);
  write_bytes(p, png_claiming(16385, 1));
  CHECK_THROWS_WITH(io::probe_image(p.string()), Catch::Contains("limit"));
}

TEST_CASE("good PNG, JPEG and BMP files read; their header sizes are parsed") {
  const fs::path d = fresh_dir("good");
  for (const std::string ext : {".png", ".jpg", ".bmp", ".ppm"}) {
    const fs::path p = d / ("img" + ext);
    write_bytes(p, encoded(ext));
    const io::ImageHeader h = io::probe_image(p.string());
    INFO(ext);
    CHECK(h.width == 64);
    CHECK(h.height == 48);
    const cv::Mat m = io::read_image(p.string(), cv::IMREAD_COLOR);
    CHECK(m.cols == 64);
    CHECK(m.rows == 48);
  }
}

TEST_CASE("truncated JPEGs and PNGs are errors, not silently grey frames") {
  const fs::path d = fresh_dir("truncated");
  for (const std::string ext : {".jpg", ".png"}) {
    auto bytes = encoded(ext);
    for (size_t keep : {bytes.size() / 2, bytes.size() - 20, size_t{30}}) {
      const fs::path p = d / ("cut" + ext);
      write_bytes(p, std::vector<unsigned char>(bytes.begin(), bytes.begin() + keep));
      INFO(ext << " cut to " << keep);
      CHECK_THROWS_WITH(io::read_image(p.string(), cv::IMREAD_COLOR),
                        Catch::Contains(p.string()) && Catch::Contains("truncated"));
    }
  }
}

TEST_CASE("the frame source turns hostile images into frame errors and goes on") {
  const fs::path d = fresh_dir("source");
  write_bytes(d / "f0.png", encoded(".png"));
  write_bytes(d / "f1.png", png_claiming(100000, 100000));
  auto jpg = encoded(".jpg");
  jpg.resize(jpg.size() / 2);
  write_bytes(d / "f2.jpg", jpg);
  write_bytes(d / "f3.png", encoded(".png"));
  auto src = io::open_source(d.string());
  io::SourceFrame f;
  std::vector<std::string> errors;
  int good = 0;
  while (src->next(f)) {
    if (f.error.empty()) {
      CHECK(f.bgr.cols == 64);
      ++good;
    } else {
      CHECK(f.bgr.empty());
      CHECK_THAT(f.error, Catch::Contains(f.name) && Catch::Contains("cannot read"));
      errors.push_back(f.error);
    }
  }
  CHECK(good == 2);
  REQUIRE(errors.size() == 2);
  CHECK_THAT(errors[0], Catch::Contains("f1.png") && Catch::Contains("limit"));
  CHECK_THAT(errors[1], Catch::Contains("f2.jpg") && Catch::Contains("truncated JPEG"));
}
