// Tests of the procedural VKITTI2-layout generator (runtime/src/io/synth.*) and `mopt synth`.
#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <set>
#include <sstream>

#include "command_util.h"
#include "mopt/error.h"
#include "synth/synth.h"

namespace fs = std::filesystem;
using namespace mopt::synth;

using mopt::test::read_file_bytes;
using mopt::test::TempDir;

namespace {

bool same(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() &&
         cv::countNonZero(a.reshape(1) != b.reshape(1)) == 0;
}

SynthOptions small_options(uint64_t seed, int frames) {
  SynthOptions o;
  o.seed = seed;
  o.frames = frames;
  o.width = 320;
  o.height = 97;
  return o;
}

// Runs the CLI; returns its exit code and puts stdout+stderr in `output`.
int run_cli(const std::string& args, std::string& output, const fs::path& log) {
  const mopt::test::CommandResult r =
      mopt::test::run_command(std::string(MOPT_CLI) + " " + args, log);
  output = r.out;
  return r.code;
}

// Per frame: visible pixel count and amodal box per track (from the rendered maps, not the plan).
struct Observed {
  std::vector<std::map<int, int>> pixels;
  std::vector<std::map<int, cv::Rect2f>> boxes;
};
Observed observe(const SynthSequence& seq) {
  Observed o;
  for (int t = 0; t < seq.num_frames(); ++t) {
    SynthFrame fr = seq.render(t);
    std::map<int, int> px;
    for (int y = 0; y < fr.instance_map.rows; ++y)
      for (int x = 0; x < fr.instance_map.cols; ++x) {
        int v = fr.instance_map.at<int32_t>(y, x);
        if (v > 0) ++px[v - 1];
      }
    std::map<int, cv::Rect2f> boxes;
    for (const SynthObject& obj : fr.objects) boxes[obj.track_id] = obj.box;
    o.pixels.push_back(px);
    o.boxes.push_back(boxes);
  }
  return o;
}

// Full occlusions found in the maps: track visible at t-1, no pixel for k = 1..3 frames while its
// box is inside the image, visible again at t+k. Returns (track, first hidden frame, k).
std::vector<std::array<int, 3>> find_full_occlusions(const Observed& o, cv::Size size) {
  std::vector<std::array<int, 3>> found;
  int n = static_cast<int>(o.pixels.size());
  std::set<int> ids;
  for (auto& b : o.boxes)
    for (auto& [id, box] : b) ids.insert(id);
  auto visible = [&](int t, int id) { return o.pixels[t].count(id) && o.pixels[t].at(id) > 0; };
  auto inside = [&](int t, int id) {
    if (!o.boxes[t].count(id)) return false;
    cv::Rect2f b = o.boxes[t].at(id);
    return b.x >= 0 && b.y >= 0 && b.x + b.width <= size.width && b.y + b.height <= size.height;
  };
  for (int id : ids) {
    for (int t = 1; t < n; ++t) {
      if (!visible(t - 1, id) || visible(t, id) || !inside(t, id)) continue;
      int k = 0;
      while (t + k < n && !visible(t + k, id) && inside(t + k, id)) ++k;
      if (t + k < n && visible(t + k, id) && k >= 1 && k <= 3) found.push_back({id, t, k});
    }
  }
  return found;
}

}  // namespace

TEST_CASE("synth: class table and colors.txt match Virtual KITTI 2", "[synth]") {
  REQUIRE(classes().size() == 14);
  CHECK(std::string(classes()[kCar].name) == "Car");
  CHECK(int(classes()[kVan].g) == 139);
  const std::string expected =
      "Category r g b\n"
      "Terrain 210 0 200\n"
      "Sky 90 200 255\n"
      "Tree 0 199 0\n"
      "Vegetation 90 240 0\n"
      "Building 140 140 140\n"
      "Road 100 60 100\n"
      "GuardRail 250 100 255\n"
      "TrafficSign 255 255 0\n"
      "TrafficLight 200 200 0\n"
      "Pole 255 130 0\n"
      "Misc 80 80 80\n"
      "Truck 160 60 60\n"
      "Car 255 127 80\n"
      "Van 0 139 139\n"
      "Undefined 0 0 0\n";
  CHECK(colors_txt() == expected);
  cv::Mat cls(1, 3, CV_8UC1);
  cls.at<uint8_t>(0, 0) = kSky;
  cls.at<uint8_t>(0, 1) = kVan;
  cls.at<uint8_t>(0, 2) = 255;
  cv::Mat color = class_map_to_color(cls);
  CHECK(color.at<cv::Vec3b>(0, 0) == cv::Vec3b(255, 200, 90));  // BGR
  CHECK(color.at<cv::Vec3b>(0, 1) == cv::Vec3b(139, 139, 0));
  CHECK(color.at<cv::Vec3b>(0, 2) == cv::Vec3b(0, 0, 0));
}

TEST_CASE("synth: options and --size parsing", "[synth]") {
  CHECK(parse_size("1242x375") == cv::Size(1242, 375));
  CHECK(parse_size("320X97") == cv::Size(320, 97));
  for (const char* bad : {"", "x", "12x", "x12", "12*34", "-5x10", "12x3a", "1e3x100"})
    CHECK_THROWS_AS(parse_size(bad), mopt::Error);
  SynthOptions o;
  o.frames = 0;
  CHECK_THROWS_WITH(validate_options(o), Catch::Contains("--frames"));
  o = SynthOptions();
  o.sequences = 0;
  CHECK_THROWS_WITH(validate_options(o), Catch::Contains("--sequences"));
  o = SynthOptions();
  o.width = 10;
  CHECK_THROWS_WITH(validate_options(o), Catch::Contains("--size"));
  CHECK_NOTHROW(validate_options(SynthOptions()));
  SynthSequence seq(small_options(1, 4), 0);
  CHECK_THROWS_AS(seq.render(4), mopt::Error);
  CHECK_THROWS_AS(seq.render(-1), mopt::Error);
}

TEST_CASE("synth: deterministic for a seed, different across seeds and sequences", "[synth]") {
  SynthOptions o = small_options(42, 12);
  SynthSequence a(o, 0), b(o, 0), other_index(o, 1);
  o.seed = 43;
  SynthSequence other_seed(o, 0);
  REQUIRE(a.tracks().size() == b.tracks().size());
  for (int t : {0, 5, 11}) {
    SynthFrame fa = a.render(t), fb = b.render(t);
    CHECK(same(fa.rgb, fb.rgb));
    CHECK(same(fa.class_map, fb.class_map));
    CHECK(same(fa.instance_map, fb.instance_map));
    CHECK_FALSE(same(fa.rgb, other_seed.render(t).rgb));
    CHECK_FALSE(same(fa.class_map, other_index.render(t).class_map));
  }
  // Rendering out of order gives the same frame (no hidden state between frames).
  SynthFrame late = a.render(11);
  SynthFrame again = b.render(11);
  CHECK(same(late.rgb, again.rgb));
  CHECK(info_txt(a.tracks()) == info_txt(b.tracks()));
}

TEST_CASE("synth: frame contents: types, classes, instance ids = trackID + 1", "[synth]") {
  SynthOptions o = small_options(7, 30);
  SynthSequence seq(o, 0);
  std::map<int, int> track_class;
  for (const SynthTrack& t : seq.tracks()) {
    track_class[t.track_id] = t.class_id;
    CHECK((t.label == "Car" || t.label == "Van" || t.label == "Truck"));
    CHECK(t.label == classes()[t.class_id].name);
  }
  REQUIRE(track_class.size() >= 3);
  std::set<int> classes_seen;
  for (int t = 0; t < seq.num_frames(); ++t) {
    SynthFrame fr = seq.render(t);
    REQUIRE(fr.rgb.type() == CV_8UC3);
    REQUIRE(fr.class_map.type() == CV_8UC1);
    REQUIRE(fr.instance_map.type() == CV_32SC1);
    REQUIRE(fr.rgb.size() == cv::Size(320, 97));
    int bad = 0;
    for (int y = 0; y < fr.class_map.rows; ++y)
      for (int x = 0; x < fr.class_map.cols; ++x) {
        int c = fr.class_map.at<uint8_t>(y, x);
        int id = fr.instance_map.at<int32_t>(y, x);
        classes_seen.insert(c);
        if (c >= kNumClasses) ++bad;
        bool thing = c >= kNumStuffClasses && c < kNumClasses;
        if (thing != (id > 0)) ++bad;  // thing pixels carry an id, stuff pixels none
        if (id > 0 && (!track_class.count(id - 1) || track_class[id - 1] != c)) ++bad;
      }
    CHECK(bad == 0);
    for (const SynthObject& obj : fr.objects) {
      CHECK(track_class.count(obj.track_id) == 1);
      CHECK(obj.depth > 5.0f);
    }
  }
  // A road scene: sky, road, building and at least one vehicle class appear.
  for (int c : {int(kSky), int(kRoad), int(kBuilding), int(kPole)})
    CHECK(classes_seen.count(c) == 1);
}

TEST_CASE("synth: every sequence has a full occlusion of 1-3 frames behind a nearer vehicle",
          "[synth]") {
  struct Case {
    uint64_t seed;
    int w, h, frames;
    bool ego;
  };
  const Case cases[] = {{0, 320, 97, 40, true}, {1, 320, 97, 40, false}, {2, 1242, 375, 30, true},
                        {3, 160, 48, 25, true}, {4, 320, 97, 3, true},   {5, 640, 194, 60, true}};
  for (const Case& c : cases) {
    for (int index = 0; index < 2; ++index) {
      SynthOptions o;
      o.seed = c.seed;
      o.width = c.w;
      o.height = c.h;
      o.frames = c.frames;
      o.ego_motion = c.ego;
      SynthSequence seq(o, index);
      INFO("seed " << c.seed << " size " << c.w << "x" << c.h << " sequence " << index);
      REQUIRE(seq.has_planned_occlusion());
      const SynthOcclusion& plan = seq.planned_occlusion();
      CHECK(plan.hidden_frames >= 1);
      CHECK(plan.hidden_frames <= 3);
      Observed obs = observe(seq);
      auto found = find_full_occlusions(obs, cv::Size(c.w, c.h));
      bool planned_found = false;
      for (auto& f : found)
        if (f[0] == plan.track_id && f[1] == plan.first_hidden_frame && f[2] == plan.hidden_frames)
          planned_found = true;
      CHECK(planned_found);
      // The occluder is nearer and its box covers the hidden vehicle's box.
      for (int t = plan.first_hidden_frame; t < plan.first_hidden_frame + plan.hidden_frames; ++t) {
        SynthFrame fr = seq.render(t);
        const SynthObject *hid = nullptr, *occ = nullptr;
        for (const SynthObject& obj : fr.objects) {
          if (obj.track_id == plan.track_id) hid = &obj;
          if (obj.track_id == plan.occluder_track_id) occ = &obj;
        }
        REQUIRE(hid != nullptr);
        REQUIRE(occ != nullptr);
        CHECK(occ->depth < hid->depth);
        CHECK((occ->box & hid->box).area() == Approx(hid->box.area()));
        CHECK(hid->visible_pixels == 0);
        CHECK(occ->visible_pixels > 0);
      }
    }
  }
  // With fewer than 3 frames no such event fits.
  SynthSequence tiny(small_options(9, 2), 0);
  CHECK_FALSE(tiny.has_planned_occlusion());
}

TEST_CASE("synth: vehicles enter and leave, at several depths, with changing scale", "[synth]") {
  for (uint64_t seed : {11u, 12u, 13u}) {
    SynthOptions o = small_options(seed, 60);
    SynthSequence seq(o, 0);
    Observed obs = observe(seq);
    int n = seq.num_frames();
    int enters = 0, leaves = 0;
    std::set<int> ids;
    for (auto& b : obs.boxes)
      for (auto& [id, box] : b) ids.insert(id);
    float min_depth = 1e9f, max_depth = 0;
    double max_scale_change = 0;
    for (int t = 0; t < n; ++t) {
      SynthFrame fr = seq.render(t);
      for (const SynthObject& obj : fr.objects) {
        min_depth = std::min(min_depth, obj.depth);
        max_depth = std::max(max_depth, obj.depth);
      }
    }
    for (int id : ids) {
      int first = -1, last = -1;
      for (int t = 0; t < n; ++t)
        if (obs.boxes[t].count(id)) {
          if (first < 0) first = t;
          last = t;
        }
      // Enters: absent in frame 0, first seen crossing the left or right image border.
      cv::Rect2f fb = obs.boxes[first].at(id), lb = obs.boxes[last].at(id);
      if (first > 0 && (fb.x < 0 || fb.x + fb.width > o.width)) ++enters;
      if (last < n - 1 && (lb.x < 0 || lb.x + lb.width > o.width)) ++leaves;
      double h0 = fb.height, h1 = lb.height;
      max_scale_change = std::max(max_scale_change, std::max(h0 / h1, h1 / h0));
    }
    INFO("seed " << seed);
    CHECK(enters >= 1);
    CHECK(leaves >= 1);
    CHECK(max_depth / min_depth > 1.5f);  // near and far lanes
    CHECK(max_scale_change > 1.03);       // scale follows depth along the way
  }
}

TEST_CASE("synth: dataset on disk in the VKITTI2 layout", "[synth]") {
  TempDir dir("synth_layout");
  SynthOptions o = small_options(5, 6);
  o.sequences = 2;
  SynthStats st = write_synthetic_dataset(dir.path.string(), o);
  CHECK(st.sequences == 2);
  CHECK(st.frames == 12);
  for (int s = 0; s < 2; ++s) {
    fs::path clone = dir.path / (s == 0 ? "Scene01" : "Scene02") / "clone";
    CHECK(read_file_bytes(clone / "colors.txt") == colors_txt());
    SynthSequence seq(o, s);
    std::string info = read_file_bytes(clone / "textgt" / "info.txt");
    CHECK(info == info_txt(seq.tracks()));
    CHECK(info.rfind("trackID label model color\n", 0) == 0);
    // info.txt parsed back: id -> label.
    std::map<int, std::string> labels;
    std::istringstream in(info);
    std::string line;
    std::getline(in, line);
    while (std::getline(in, line)) {
      std::istringstream ls(line);
      int id;
      std::string label, model, color;
      REQUIRE(static_cast<bool>(ls >> id >> label >> model >> color));
      labels[id] = label;
    }
    REQUIRE(labels.size() == seq.tracks().size());
    // Colour -> class name from colors.txt.
    std::map<std::array<int, 3>, std::string> names;
    for (const ClassInfo& c : classes()) names[{c.b, c.g, c.r}] = c.name;
    for (int t = 0; t < 6; ++t) {
      char rgb[64], cls[64], ins[64];
      std::snprintf(rgb, sizeof rgb, "rgb_%05d.jpg", t);
      std::snprintf(cls, sizeof cls, "classgt_%05d.png", t);
      std::snprintf(ins, sizeof ins, "instancegt_%05d.png", t);
      cv::Mat img =
          cv::imread((clone / "frames/rgb/Camera_0" / rgb).string(), cv::IMREAD_UNCHANGED);
      cv::Mat cmap = cv::imread((clone / "frames/classSegmentation/Camera_0" / cls).string(),
                                cv::IMREAD_UNCHANGED);
      cv::Mat imap = cv::imread((clone / "frames/instanceSegmentation/Camera_0" / ins).string(),
                                cv::IMREAD_UNCHANGED);
      REQUIRE(!img.empty());
      REQUIRE(!cmap.empty());
      REQUIRE(!imap.empty());
      CHECK(img.type() == CV_8UC3);
      CHECK(cmap.type() == CV_8UC3);
      CHECK(imap.type() == CV_8UC1);
      CHECK(img.size() == cv::Size(320, 97));
      SynthFrame fr = seq.render(t);
      cv::Mat imap32;
      imap.convertTo(imap32, CV_32S);
      CHECK(same(imap32, fr.instance_map));  // lossless and exact
      CHECK(same(cmap, class_map_to_color(fr.class_map)));
      int bad = 0;
      for (int y = 0; y < cmap.rows; ++y)
        for (int x = 0; x < cmap.cols; ++x) {
          cv::Vec3b c = cmap.at<cv::Vec3b>(y, x);
          auto it = names.find({c[0], c[1], c[2]});
          if (it == names.end()) {
            ++bad;
            continue;
          }
          int id = imap.at<uint8_t>(y, x);
          if (id > 0 && (!labels.count(id - 1) || labels[id - 1] != it->second)) ++bad;
        }
      CHECK(bad == 0);
    }
    for (auto& e : fs::recursive_directory_iterator(clone))
      CHECK(e.path().extension() != ".tmp");  // atomic writes leave no temporaries
  }
  // Same seed, same bytes.
  TempDir again("synth_layout_again");
  write_synthetic_dataset(again.path.string(), o);
  for (const char* rel : {"Scene02/clone/frames/rgb/Camera_0/rgb_00004.jpg",
                          "Scene02/clone/frames/classSegmentation/Camera_0/classgt_00004.png",
                          "Scene02/clone/frames/instanceSegmentation/Camera_0/instancegt_00004.png",
                          "Scene01/clone/textgt/info.txt"})
    CHECK(read_file_bytes(dir.path / rel) == read_file_bytes(again.path / rel));
}

TEST_CASE("synth: mopt synth CLI writes a dataset and rejects bad arguments", "[synth][cli]") {
  TempDir dir("synth_cli");
  fs::path out = dir.path / "data";
  fs::path log = dir.path / "log.txt";
  std::string text;
  int rc = run_cli(
      "synth --out " + out.string() + " --sequences 1 --frames 4 --seed 3 --size 200x60 --png",
      text, log);
  INFO(text);
  REQUIRE(rc == 0);
  CHECK(text.find("frames/s") != std::string::npos);
  cv::Mat img = cv::imread((out / "Scene01/clone/frames/rgb/Camera_0/rgb_00003.png").string(),
                           cv::IMREAD_UNCHANGED);
  REQUIRE(!img.empty());
  CHECK(img.size() == cv::Size(200, 60));
  // PNG rgb is lossless: identical to the in-memory frame.
  SynthOptions o;
  o.seed = 3;
  o.frames = 4;
  o.width = 200;
  o.height = 60;
  CHECK(same(img, SynthSequence(o, 0).render(3).rgb));
  CHECK(
      fs::exists(out / "Scene01/clone/frames/instanceSegmentation/Camera_0/instancegt_00003.png"));
  CHECK(fs::exists(out / "Scene01/clone/textgt/info.txt"));

  rc = run_cli("synth --out " + out.string() + " --frames 0", text, log);
  CHECK(rc == 1);
  CHECK(text.find("mopt: error: synth: --frames") != std::string::npos);
  rc = run_cli("synth --out " + out.string() + " --size 1242by375", text, log);
  CHECK(rc == 1);
  CHECK(text.find("mopt: error: synth: bad --size '1242by375'") != std::string::npos);
  // An output path below a regular file cannot be created.
  std::ofstream(dir.path / "file") << "x";
  rc = run_cli("synth --out " + (dir.path / "file" / "sub").string() + " --frames 2 --size 128x40",
               text, log);
  CHECK(rc == 1);
  CHECK(text.find("mopt: error: synth: cannot create output directory") != std::string::npos);
  rc = run_cli("synth --frames 2", text, log);  // --out is required
  CHECK(rc != 0);
}

TEST_CASE("synth: instance PNGs switch to 16 bits above 255 tracks", "[synth]") {
  TempDir dir("synth_wide");
  SynthOptions o;
  o.seed = 2;
  o.frames = 2000;
  o.width = 128;
  o.height = 40;
  write_synthetic_dataset(dir.path.string(), o);
  SynthSequence seq(o, 0);
  REQUIRE(seq.tracks().size() > 255);
  fs::path ins = dir.path / "Scene01/clone/frames/instanceSegmentation/Camera_0";
  int max_id = 0;
  for (int t = 0; t < o.frames; ++t) {
    char name[64];
    std::snprintf(name, sizeof name, "instancegt_%05d.png", t);
    cv::Mat m = cv::imread((ins / name).string(), cv::IMREAD_UNCHANGED);
    REQUIRE(m.type() == CV_16UC1);
    cv::Mat m32;
    m.convertTo(m32, CV_32S);
    CHECK(same(m32, seq.render(t).instance_map));
    double mx;
    cv::minMaxLoc(m32, nullptr, &mx);
    max_id = std::max(max_id, static_cast<int>(mx));
  }
  CHECK(max_id > 255);  // ids past the 8-bit range really occur
}
