// Readers of each ground-truth/prediction format, on small generated files, including broken ones.
#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "datasets/classes.h"
#include "datasets/readers.h"
#include "datasets/rle.h"
#include "mopt/error.h"

namespace fs = std::filesystem;
using namespace mopt::datasets;

namespace {

fs::path scratch(const std::string& name) {
  fs::path p = fs::path(MOPT_BINARY_DIR) / "test_eval_readers" / name;
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

void write_text(const fs::path& p, const std::string& s) {
  fs::create_directories(p.parent_path());
  std::ofstream(p) << s;
}

template <typename F>
std::string error_of(F f) {
  try {
    f();
  } catch (const mopt::Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST_CASE("readers: mopt label PNG") {
  const fs::path d = scratch("mopt");
  cv::Mat m = (cv::Mat_<uint16_t>(1, 4) << 65535, 12003, 5000, 999);
  const std::string p = (d / "0001_000042.png").string();
  REQUIRE(cv::imwrite(p, m));
  const auto f = read_mopt_png(p);
  CHECK(f.class_map.at<uint8_t>(0, 0) == 255);
  CHECK(f.class_map.at<uint8_t>(0, 1) == 12);
  CHECK(f.track_map.at<int32_t>(0, 1) == 3);
  CHECK(f.class_map.at<uint8_t>(0, 2) == 5);
  CHECK(f.track_map.at<int32_t>(0, 2) == 0);
  CHECK(f.class_map.at<uint8_t>(0, 3) == 0);
  CHECK(f.track_map.at<int32_t>(0, 3) == 999);
  // Flat folder: sequence = the name up to the first '_', frame = the last integer.
  const auto refs = list_frames(Format::kMopt, d.string());
  REQUIRE(refs.size() == 1);
  CHECK(refs[0].sequence == "0001");
  CHECK(refs[0].frame == 42);
  // 8-bit PNG, broken file, missing file: errors that name the file.
  const std::string p8 = (d / "eight.png").string();
  cv::imwrite(p8, cv::Mat(2, 2, CV_8UC1, cv::Scalar(3)));
  CHECK(error_of([&] { read_mopt_png(p8); }).find("eight.png: expected a 16-bit") !=
        std::string::npos);
  write_text(d / "broken.png", "\x89PNG garbage");
  CHECK(error_of([&] { read_mopt_png((d / "broken.png").string()); }).find("broken.png") !=
        std::string::npos);
  CHECK(error_of([&] {
          read_mopt_png((d / "nope.png").string());
        }).find("nope.png: file not found") != std::string::npos);
}

TEST_CASE("readers: frame numbers and ordering") {
  CHECK(frame_number("a/classgt_00012.png") == 12);
  CHECK(frame_number("x7_y22.png") == 22);
  CHECK(frame_number("000010.label") == 10);
  CHECK_THROWS_AS(frame_number("none.png"), mopt::Error);
  // Folders give sequences; listing is sorted by (sequence, frame number), not by name.
  const fs::path d = scratch("order");
  cv::Mat m(1, 1, CV_16UC1, cv::Scalar(0));
  for (const char* n : {"b/10.png", "b/9.png", "a/100.png", "a/2.png"}) {
    fs::create_directories((d / n).parent_path());
    cv::imwrite((d / n).string(), m);
  }
  const auto refs = list_frames(Format::kMopt, d.string());
  REQUIRE(refs.size() == 4);
  CHECK(refs[0].sequence == "a");
  CHECK(refs[0].frame == 2);
  CHECK(refs[1].frame == 100);
  CHECK(refs[2].sequence == "b");
  CHECK(refs[2].frame == 9);
  CHECK(refs[3].frame == 10);
  // Two files with the same (sequence, frame) are refused.
  cv::imwrite((d / "a" / "x_002.png").string(), m);
  CHECK(error_of([&] { list_frames(Format::kMopt, d.string()); }).find("are both frame 2") !=
        std::string::npos);
}

TEST_CASE(
    "readers: Virtual KITTI 2 with both folder spellings and colors.txt and palette instances") {
  const fs::path d = scratch("vkitti2");
  const ClassSet cs = ClassSet::builtin("vkitti2");
  // Scene01/clone in the dataset's layout; Scene02/fog in the frames/Camera_0/classSegmentation
  // one.
  const fs::path c1 = d / "Scene01/clone/frames/classSegmentation/Camera_0/classgt_00003.png";
  const fs::path i1 = d / "Scene01/clone/frames/instanceSegmentation/Camera_0/instancegt_00003.png";
  const fs::path c2 = d / "Scene02/fog/frames/Camera_0/classSegmentation/classgt_00007.png";
  const fs::path i2 = d / "Scene02/fog/frames/Camera_0/instanceSegmentation/instancegt_00007.png";
  for (const auto& p : {c1, i1, c2, i2}) fs::create_directories(p.parent_path());
  // BGR pixels: Road (100,60,100), Car (255,127,80), Undefined (0,0,0).
  cv::Mat cls(1, 3, CV_8UC3);
  cls.at<cv::Vec3b>(0, 0) = {100, 60, 100};
  cls.at<cv::Vec3b>(0, 1) = {80, 127, 255};
  cls.at<cv::Vec3b>(0, 2) = {0, 0, 0};
  cv::Mat inst = (cv::Mat_<uint16_t>(1, 3) << 9, 5, 0);  // trackID+1; ignored on Road
  REQUIRE(cv::imwrite(c1.string(), cls));
  REQUIRE(cv::imwrite(i1.string(), inst));
  REQUIRE(cv::imwrite(c2.string(), cls));
  cv::Mat inst8;
  inst.convertTo(inst8, CV_8U);
  REQUIRE(cv::imwrite(i2.string(), inst8));
  write_text(d / "Scene01/clone/colors.txt",
             "Category r g b\nRoad 100 60 100\nCar 255 127 80\nUndefined 0 0 0\n");
  const auto refs = list_frames(Format::kVkitti2, d.string(), 0);
  REQUIRE(refs.size() == 2);
  CHECK(refs[0].sequence == "Scene01/clone");
  CHECK(refs[0].frame == 3);
  CHECK(refs[0].path2 == i1.string());
  CHECK(refs[1].sequence == "Scene02/fog");
  CHECK(refs[1].path2 == i2.string());
  const ColorMap colors = load_vkitti2_colors((d / "Scene01/clone/colors.txt").string(), cs);
  for (const auto& r : refs) {
    const auto f = read_vkitti2(r.path, r.path2, colors, cs);
    CHECK(f.class_map.at<uint8_t>(0, 0) == 5);
    CHECK(f.track_map.at<int32_t>(0, 0) == 0);
    CHECK(f.class_map.at<uint8_t>(0, 1) == 12);
    CHECK(f.track_map.at<int32_t>(0, 1) == 5);
    CHECK(f.class_map.at<uint8_t>(0, 2) == 255);
  }
  // The built-in colours agree with colors.txt.
  CHECK(colors_from_classes(cs).at((255u << 16) | (127u << 8) | 80u) == 12);
  // A colour that is no class: error naming the file and the pixel.
  cls.at<cv::Vec3b>(0, 2) = {1, 2, 3};
  REQUIRE(cv::imwrite(c1.string(), cls));
  CHECK(error_of([&] {
          read_vkitti2(c1.string(), i1.string(), colors, cs);
        }).find("classgt_00003.png: colour (3,2,1) at (2,0)") != std::string::npos);
  write_text(d / "bad_colors.txt", "Category r g b\nPlasma 1 2 3\n");
  CHECK(error_of([&] {
          load_vkitti2_colors((d / "bad_colors.txt").string(), cs);
        }).find("bad_colors.txt:2: class 'Plasma'") != std::string::npos);
  CHECK_THROWS_AS(list_frames(Format::kVkitti2, (d / "Scene01").string(), 1), mopt::Error);
  // An 8-bit palette PNG (tests/fixtures/eval/instancegt_palette.png, 4x2, palette entry 4 repeats
  // entry 0's black): indices come back, not colours, and the first index wins for a repeated
  // colour.
  const cv::Mat idx =
      read_index_png(std::string(MOPT_SOURCE_DIR) + "/tests/fixtures/eval/instancegt_palette.png");
  REQUIRE(idx.size() == cv::Size(4, 2));
  const cv::Mat expect = (cv::Mat_<uint16_t>(2, 4) << 0, 1, 2, 0, 3, 3, 0, 1);
  CHECK(cv::countNonZero(idx != expect) == 0);
}

TEST_CASE("readers: KITTI-MOTS PNG and txt") {
  const fs::path d = scratch("kitti_mots");
  cv::Mat m = (cv::Mat_<uint16_t>(1, 4) << 0, 1005, 2000, 10000);
  REQUIRE(cv::imwrite((d / "000001.png").string(), m));
  const auto f = read_kitti_mots_png((d / "000001.png").string());
  CHECK(f.class_map.at<uint8_t>(0, 0) == 0);
  CHECK(f.class_map.at<uint8_t>(0, 1) == 1);
  CHECK(f.track_map.at<int32_t>(0, 1) == 6);  // instance + 1
  CHECK(f.class_map.at<uint8_t>(0, 2) == 2);
  CHECK(f.track_map.at<int32_t>(0, 2) == 1);
  CHECK(f.class_map.at<uint8_t>(0, 3) == 255);

  cv::Mat a(3, 4, CV_8UC1, cv::Scalar(0)), b(3, 4, CV_8UC1, cv::Scalar(0)),
      ig(3, 4, CV_8UC1, cv::Scalar(0));
  a(cv::Rect(0, 0, 2, 2)).setTo(1);
  b(cv::Rect(2, 1, 2, 2)).setTo(1);
  ig.at<uint8_t>(2, 0) = 1;
  const std::string txt = "5 1002 1 3 4 " + rle_encode(a) + "\n5 2007 2 3 4 " + rle_encode(b) +
                          "\n\n9 10000 10 3 4 " + rle_encode(ig) + "\n";
  write_text(d / "txt" / "0002.txt", txt);
  const auto refs = list_frames(Format::kKittiMotsTxt, (d / "txt").string());
  REQUIRE(refs.size() == 2);
  CHECK(refs[0].sequence == "0002");
  CHECK(refs[0].frame == 5);
  CHECK(refs[1].frame == 9);
  KittiMotsTxt t((d / "txt" / "0002.txt").string());
  const auto f5 = t.frame(5, 3, 4);
  CHECK(f5.class_map.at<uint8_t>(0, 0) == 1);
  CHECK(f5.track_map.at<int32_t>(1, 1) == 3);
  CHECK(f5.class_map.at<uint8_t>(2, 3) == 2);
  CHECK(f5.track_map.at<int32_t>(2, 3) == 8);
  CHECK(f5.class_map.at<uint8_t>(2, 0) == 0);
  CHECK(cv::countNonZero(f5.class_map) == 8);
  const auto f9 = t.frame(9, 3, 4);
  CHECK(f9.class_map.at<uint8_t>(2, 0) == 255);
  const auto f7 = t.frame(7, 3, 4);  // no lines: all background
  CHECK(cv::countNonZero(f7.class_map) == 0);
  // Broken files: overlap, bad RLE, short line.
  write_text(d / "bad1.txt",
             "1 1001 1 3 4 " + rle_encode(a) + "\n1 1002 1 3 4 " + rle_encode(a) + "\n");
  CHECK(error_of([&] {
          read_kitti_mots_txt((d / "bad1.txt").string());
        }).find("bad1.txt:2: mask overlaps") != std::string::npos);
  write_text(d / "bad2.txt", "1 1001 1 3 4 9\n");
  CHECK(error_of([&] { read_kitti_mots_txt((d / "bad2.txt").string()); }).find("bad2.txt:1") !=
        std::string::npos);
  write_text(d / "bad3.txt", "1 1001 1 3\n");
  CHECK(error_of([&] {
          read_kitti_mots_txt((d / "bad3.txt").string());
        }).find("bad3.txt:1: expected") != std::string::npos);
}

TEST_CASE("readers: hostile KITTI-MOTS sizes and image headers are refused before allocating") {
  const fs::path d = scratch("hostile");
  // 25 bytes that asked for a 10 GB class map and a 40 GB track map.
  write_text(d / "huge.txt", "5 1001 1 100000 100000 0\n");
  const std::string e = error_of([&] { read_kitti_mots_txt((d / "huge.txt").string()); });
  CHECK_THAT(e, Catch::Contains("huge.txt:1") && Catch::Contains("100000x100000") &&
                    Catch::Contains("limit"));
  write_text(d / "zero.txt", "5 1001 1 0 7 0\n");
  CHECK_THAT(error_of([&] { read_kitti_mots_txt((d / "zero.txt").string()); }),
             Catch::Contains("zero.txt:1"));
  // A label PNG whose header claims 100000 x 100000 (16-bit grey): refused by its header.
  std::vector<unsigned char> v{137, 80,  78,  71,  13,  10,   26,   10,   0,   0, 0,    13,
                               'I', 'H', 'D', 'R', 0,   1,    0x86, 0xA0, 0,   1, 0x86, 0xA0,
                               16,  0,   0,   0,   0,   0,    0,    0,    0,   0, 0,    0,
                               0,   'I', 'E', 'N', 'D', 0xAE, 0x42, 0x60, 0x82};
  std::ofstream(d / "000001.png", std::ios::binary)
      .write(reinterpret_cast<const char*>(v.data()), static_cast<std::streamsize>(v.size()));
  CHECK_THAT(error_of([&] { read_mopt_png((d / "000001.png").string()); }),
             Catch::Contains("000001.png") && Catch::Contains("limit"));
  CHECK_THAT(error_of([&] { read_kitti_mots_png((d / "000001.png").string()); }),
             Catch::Contains("000001.png") && Catch::Contains("limit"));
}

TEST_CASE("readers: SemanticKITTI .label and class maps") {
  const fs::path d = scratch("semkitti");
  const std::vector<uint32_t> labels = {(5u << 16) | 10u, 40u, 0u, (2u << 16) | 252u, 99u, 81u};
  fs::create_directories(d / "08" / "labels");
  {
    std::ofstream out(d / "08" / "labels" / "000004.label", std::ios::binary);
    out.write(reinterpret_cast<const char*>(labels.data()), labels.size() * 4);
  }
  const auto refs = list_frames(Format::kSemanticKitti, d.string());
  REQUIRE(refs.size() == 1);
  CHECK(refs[0].sequence == "08");
  CHECK(refs[0].frame == 4);
  const auto f = read_semantickitti_label(refs[0].path, builtin_semantickitti_map());
  REQUIRE(f.class_map.cols == 6);
  CHECK(f.class_map.at<uint8_t>(0, 0) == 11);  // car
  CHECK(f.track_map.at<int32_t>(0, 0) == 5);
  CHECK(f.class_map.at<uint8_t>(0, 1) == 0);  // road
  CHECK(f.class_map.at<uint8_t>(0, 2) == 255);
  CHECK(f.class_map.at<uint8_t>(0, 3) == 11);  // moving car -> car
  CHECK(f.track_map.at<int32_t>(0, 3) == 2);
  CHECK(f.class_map.at<uint8_t>(0, 4) == 255);
  CHECK(f.class_map.at<uint8_t>(0, 5) == 10);  // traffic-sign
  write_text(d / "map.json", R"({"learning_map": {"10": 1, "40": 0}})");
  const LabelMap lm = load_label_map((d / "map.json").string());
  CHECK(lm[10] == 1);
  CHECK(lm[40] == 0);
  CHECK(lm[81] == 255);
  write_text(d / "badmap.json", R"({"ten": 1})");
  CHECK_THROWS_AS(load_label_map((d / "badmap.json").string()), mopt::Error);
  write_text(d / "odd.label", "abcde");
  CHECK(error_of([&] {
          read_semantickitti_label((d / "odd.label").string(), lm);
        }).find("odd.label: size is not a multiple of 4") != std::string::npos);
}

TEST_CASE("readers: SemanticKITTI GT tracks are (class, instance) and huge files are refused") {
  const fs::path d = scratch("semkitti_gt");
  // car inst 5, truck (raw 18 -> 14) inst 5, road (stuff) inst 3, car inst 0, moving car inst 5,
  // unlabeled (void) inst 7.
  const std::vector<uint32_t> labels = {(5u << 16) | 10u,  (5u << 16) | 18u, (3u << 16) | 40u, 10u,
                                        (5u << 16) | 252u, (7u << 16) | 0u};
  {
    std::ofstream out(d / "000000.label", std::ios::binary);
    out.write(reinterpret_cast<const char*>(labels.data()), labels.size() * 4);
  }
  const std::string path = (d / "000000.label").string();
  const ClassSet sk = ClassSet::builtin("semantickitti");
  const auto f = read_semantickitti_label(path, builtin_semantickitti_map(), &sk);
  REQUIRE(f.class_map.cols == 6);
  CHECK(f.track_map.at<int32_t>(0, 0) == ((11 << 16) | 5));
  CHECK(f.class_map.at<uint8_t>(0, 1) == 14);
  CHECK(f.track_map.at<int32_t>(0, 1) == ((14 << 16) | 5));  // not the car's track
  CHECK(f.track_map.at<int32_t>(0, 2) == 0);                 // stuff
  CHECK(f.track_map.at<int32_t>(0, 3) == 0);                 // thing without instance (crowd)
  CHECK(f.track_map.at<int32_t>(0, 4) == ((11 << 16) | 5));  // moving car = the same car
  CHECK(f.class_map.at<uint8_t>(0, 5) == 255);
  CHECK(f.track_map.at<int32_t>(0, 5) == 0);
  // Predictions keep the written track id.
  const auto p = read_semantickitti_label(path, builtin_semantickitti_map());
  CHECK(p.track_map.at<int32_t>(0, 1) == 5);
  // An empty file is one void point; a file over 2^27 points is refused before reading (sparse).
  { std::ofstream(d / "empty.label", std::ios::binary); }
  const auto e =
      read_semantickitti_label((d / "empty.label").string(), builtin_semantickitti_map());
  CHECK(e.class_map.cols == 1);
  CHECK(e.class_map.at<uint8_t>(0, 0) == 255);
  { std::ofstream(d / "huge.label", std::ios::binary); }
  fs::resize_file(d / "huge.label", static_cast<uintmax_t>(kMaxLabelPoints + 1) * 4);
  CHECK(error_of([&] {
          read_semantickitti_label((d / "huge.label").string(), builtin_semantickitti_map());
        }).find("huge.label: 134217729 points is more than the 2^27") != std::string::npos);
  fs::remove(d / "huge.label");
  // Format detection: .label files anywhere below the root.
  CHECK(detect_format(d.string(), Format::kVkitti2) == Format::kSemanticKitti);
  const fs::path none = scratch("semkitti_none");
  write_text(none / "a" / "x.png", "");
  CHECK(detect_format(none.string(), Format::kVkitti2) == Format::kVkitti2);
}

TEST_CASE("readers: class definition files and built-ins") {
  const ClassSet v = ClassSet::builtin("vkitti2");
  CHECK(v.size() == 14);
  CHECK(v.num_things() == 3);
  CHECK(v.find("car") == 12);
  CHECK(v[11].name == "Truck");
  CHECK(ClassSet::builtin("semantickitti").size() == 19);
  CHECK(ClassSet::builtin("semantickitti").num_things() == 8);
  CHECK(ClassSet::builtin("kitti-mots")[2].name == "pedestrian");
  const fs::path d = scratch("classes");
  write_text(
      d / "ok.json",
      R"({"name": "mine", "classes": [{"id": 1, "name": "car", "thing": true, "color": [1,2,3]},
                 {"id": 0, "name": "road"}]})");
  const ClassSet c = ClassSet::load_json((d / "ok.json").string());
  CHECK(c.name() == "mine");
  CHECK(c.size() == 2);
  CHECK(c.is_thing(1));
  CHECK_FALSE(c.is_thing(0));
  CHECK(c[1].rgb[2] == 3);
  write_text(d / "gap.json", R"({"classes": [{"id": 0, "name": "a"}, {"id": 2, "name": "b"}]})");
  CHECK(error_of([&] {
          ClassSet::load_json((d / "gap.json").string());
        }).find("gap.json: class ids") != std::string::npos);
  write_text(d / "broken.json", "{\"classes\": [");
  CHECK(error_of([&] {
          ClassSet::load_json((d / "broken.json").string());
        }).find("broken.json: not valid JSON") != std::string::npos);
  CHECK_THROWS_AS(ClassSet::from_spec((d / "missing.json").string()), mopt::Error);
}

TEST_CASE("readers: mopt run's side outputs next to the labels are not frames") {
  const fs::path d = scratch("run_out");
  cv::Mat m(1, 1, CV_16UC1, cv::Scalar(0));
  cv::Mat rgb(1, 1, CV_8UC3, cv::Scalar(0, 0, 0));
  cv::imwrite((d / "000001.png").string(), m);
  cv::imwrite((d / "000002.png").string(), m);
  for (const char* sub : {"overlay", "kitti-mots/seq", "segments"}) {
    fs::create_directories(d / sub);
    cv::imwrite((d / sub / "000001.png").string(), rgb);
  }
  const auto refs = list_frames(Format::kMopt, d.string());
  REQUIRE(refs.size() == 2);
  CHECK(refs[0].sequence == refs[1].sequence);
  CHECK(refs[1].frame == 2);
}
