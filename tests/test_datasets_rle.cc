// COCO compressed RLE: hand-made strings, round trips and broken input.
#include <catch2/catch.hpp>
#include <opencv2/imgproc.hpp>

#include "datasets/rle.h"
#include "mopt/error.h"

using namespace mopt::datasets;

TEST_CASE("rle: hand-made strings") {
  // 2x2 mask, column-major: 0 at (0,0), 1 at (1,0) and (0,1), 0 at (1,1) -> runs 1,2,1.
  cv::Mat m = (cv::Mat_<uint8_t>(2, 2) << 0, 1, 1, 0);
  CHECK(rle_counts(m) == std::vector<uint32_t>{1, 2, 1});
  CHECK(rle_encode(m) == "121");
  // Counts after the second are deltas to the one two before: 1-3 = -2 -> 'N' (30 + 48).
  CHECK(rle_string_to_counts("532N", "t") == std::vector<int64_t>{5, 3, 2, 1});
  CHECK(rle_counts_to_string({5, 3, 2, 1}) == "532N");
  // 100 = 4 + 3*32: low group with the continuation bit (4|0x20)+48 = 'T', then '3'.
  CHECK(rle_string_to_counts("T3", "t") == std::vector<int64_t>{100});
  CHECK(rle_counts_to_string({100}) == "T3");
  const cv::Mat d = rle_decode("121", 2, 2, "t");
  CHECK(cv::countNonZero(d != m) == 0);
}

TEST_CASE("rle: the KITTI-MOTS documentation example decodes to a 375x1242 mask") {
  const std::string s =
      "WSV:2d;1O10000O10000O1O100O100O1O100O1000000000000000O100O102N5K00O1O1N2O110OO2O001O1NTga3";
  const cv::Mat m = rle_decode(s, 375, 1242, "example");
  CHECK(m.rows == 375);
  CHECK(m.cols == 1242);
  CHECK(cv::countNonZero(m) == 283);  // the sum of the odd runs, by an independent decoder
  // The first run of zeros is 333927 pixels: column 890 (333927 / 375), row 177.
  CHECK(m.at<uint8_t>(177, 890) == 1);
  CHECK(m.at<uint8_t>(176, 890) == 0);
  CHECK(rle_encode(m) == s);
}

TEST_CASE("rle: round trips of generated masks") {
  cv::RNG rng(7);
  for (int it = 0; it < 50; ++it) {
    const int h = 1 + rng.uniform(0, 40), w = 1 + rng.uniform(0, 40);
    cv::Mat m(h, w, CV_8UC1, cv::Scalar(0));
    const int blobs = rng.uniform(0, 4);
    for (int b = 0; b < blobs; ++b)
      cv::circle(m, {rng.uniform(0, w), rng.uniform(0, h)}, rng.uniform(1, 15), cv::Scalar(1), -1);
    if (it == 1) m.setTo(1);  // a mask that starts with a run of ones: the first count is 0
    const std::string s = rle_encode(m);
    const cv::Mat back = rle_decode(s, h, w, "rt");
    REQUIRE(cv::countNonZero(back != m) == 0);
    if (it == 1) CHECK(rle_counts(m).front() == 0);
  }
}

TEST_CASE("rle: broken strings are refused") {
  CHECK_THROWS_AS(rle_decode("121", 3, 3, "t"), mopt::Error);  // 4 pixels, not 9
  CHECK_THROWS_AS(rle_decode("T", 10, 10, "t"), mopt::Error);  // ends inside a number
  CHECK_THROWS_AS(rle_decode("1~1", 2, 2, "t"), mopt::Error);  // '~' is outside '0'..'o'
  CHECK_THROWS_AS(rle_decode("5", 2, 2, "t"), mopt::Error);    // more than 4 pixels
  CHECK_THROWS_AS(rle_decode("53N", 2, 5, "t"), mopt::Error);  // 5, 3, then a negative run
  try {
    rle_decode("1 1", 2, 2, "file.txt:3");
    FAIL("no error");
  } catch (const mopt::Error& e) {
    CHECK(std::string(e.what()).find("file.txt:3") != std::string::npos);
  }
}
