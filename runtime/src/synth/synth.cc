// Procedural Virtual-KITTI-2-style sequences (synth.h, docs/synth.md): the class table, the
// SynthSequence API and the dataset writer. The generator itself: synth_internal.h.
#include "synth/synth.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <sstream>

#include "io/writers.h"
#include "mopt/error.h"
#include "synth/synth_internal.h"

namespace mopt::synth {

namespace fs = std::filesystem;

const std::array<ClassInfo, kNumClasses>& classes() {
  static const std::array<ClassInfo, kNumClasses> table = {{
      {"Terrain", 210, 0, 200},
      {"Sky", 90, 200, 255},
      {"Tree", 0, 199, 0},
      {"Vegetation", 90, 240, 0},
      {"Building", 140, 140, 140},
      {"Road", 100, 60, 100},
      {"GuardRail", 250, 100, 255},
      {"TrafficSign", 255, 255, 0},
      {"TrafficLight", 200, 200, 0},
      {"Pole", 255, 130, 0},
      {"Misc", 80, 80, 80},
      {"Truck", 160, 60, 60},
      {"Car", 255, 127, 80},
      {"Van", 0, 139, 139},
  }};
  return table;
}

// -------------------------------------------------------------------------------------------------------

void validate_options(const SynthOptions& o) {
  if (o.sequences < 1 || o.sequences > 9999)
    throw Error("synth: --sequences must be in 1..9999 (got " + std::to_string(o.sequences) + ")");
  if (o.frames < 1 || o.frames > 100000)
    throw Error("synth: --frames must be in 1..100000 (got " + std::to_string(o.frames) + ")");
  if (o.width < 128 || o.height < 40 || o.width > 8192 || o.height > 8192)
    throw Error("synth: --size must be at least 128x40 and at most 8192x8192 (got " +
                std::to_string(o.width) + "x" + std::to_string(o.height) + ")");
}

cv::Size parse_size(const std::string& text) {
  auto bad = [&] {
    return Error("synth: bad --size '" + text + "' (expected WIDTHxHEIGHT, e.g. 1242x375)");
  };
  size_t xpos = text.find_first_of("xX");
  if (xpos == std::string::npos || xpos == 0 || xpos + 1 >= text.size()) throw bad();
  auto parse = [&](const std::string& s) {
    if (s.empty() || s.size() > 6) throw bad();
    for (char ch : s)
      if (ch < '0' || ch > '9') throw bad();
    return std::stoi(s);
  };
  return cv::Size(parse(text.substr(0, xpos)), parse(text.substr(xpos + 1)));
}

SynthSequence::SynthSequence(const SynthOptions& options, int index)
    : impl_(std::make_unique<Impl>()) {
  if (index < 0) throw Error("synth: negative sequence index");
  impl_->init(options, index);
}
SynthSequence::~SynthSequence() = default;
SynthSequence::SynthSequence(SynthSequence&&) noexcept = default;
SynthSequence& SynthSequence::operator=(SynthSequence&&) noexcept = default;
int SynthSequence::num_frames() const { return impl_->M; }
cv::Size SynthSequence::size() const { return cv::Size(impl_->W, impl_->H); }
const std::vector<SynthTrack>& SynthSequence::tracks() const { return impl_->tracks; }
bool SynthSequence::has_planned_occlusion() const { return impl_->has_occlusion; }
const SynthOcclusion& SynthSequence::planned_occlusion() const { return impl_->occlusion; }
SynthFrame SynthSequence::render(int frame) const {
  if (frame < 0 || frame >= impl_->M)
    throw Error("synth: frame " + std::to_string(frame) + " out of range 0.." +
                std::to_string(impl_->M - 1));
  return impl_->render(frame, false);
}

std::string colors_txt() {
  std::ostringstream s;
  s << "Category r g b\n";
  for (const ClassInfo& c : classes())
    s << c.name << ' ' << int(c.r) << ' ' << int(c.g) << ' ' << int(c.b) << '\n';
  s << "Undefined 0 0 0\n";
  return s.str();
}

std::string info_txt(const std::vector<SynthTrack>& tracks) {
  std::ostringstream s;
  s << "trackID label model color\n";
  for (const SynthTrack& t : tracks)
    s << t.track_id << ' ' << t.label << ' ' << t.model << ' ' << t.color << '\n';
  return s.str();
}

cv::Mat class_map_to_color(const cv::Mat& class_map) {
  if (class_map.type() != CV_8UC1) throw Error("synth: class map must be CV_8UC1");
  cv::Mat lut(1, 256, CV_8UC3, cv::Scalar(0, 0, 0));
  for (int i = 0; i < kNumClasses; ++i) {
    const ClassInfo& c = classes()[i];
    lut.at<cv::Vec3b>(0, i) = cv::Vec3b(c.b, c.g, c.r);
  }
  cv::Mat three, out;
  cv::cvtColor(class_map, three, cv::COLOR_GRAY2BGR);
  cv::LUT(three, lut, out);
  return out;
}

std::string scene_name(int index) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "Scene%02d", index + 1);
  return buf;
}

namespace {

void make_dirs(const fs::path& p) {
  std::error_code ec;
  fs::create_directories(p, ec);
  if (ec || !fs::is_directory(p))
    throw Error("synth: cannot create output directory '" + p.string() + "'" +
                (ec ? ": " + ec.message() : ""));
}

}  // namespace

SynthStats write_synthetic_dataset(const std::string& out_dir, const SynthOptions& options) {
  validate_options(options);
  if (out_dir.empty()) throw Error("synth: --out is empty");
  using Clock = std::chrono::steady_clock;
  auto t_start = Clock::now();
  std::clock_t c_start = std::clock();
  SynthStats stats;
  const std::vector<int> jpg = {cv::IMWRITE_JPEG_QUALITY, 95};
  const std::vector<int> png = {cv::IMWRITE_PNG_COMPRESSION, 1};
  make_dirs(out_dir);
  for (int s = 0; s < options.sequences; ++s) {
    SynthSequence seq(options, s);
    fs::path clone = fs::path(out_dir) / scene_name(s) / "clone";
    fs::path rgb_dir = clone / "frames" / "rgb" / "Camera_0";
    fs::path cls_dir = clone / "frames" / "classSegmentation" / "Camera_0";
    fs::path ins_dir = clone / "frames" / "instanceSegmentation" / "Camera_0";
    for (const fs::path& d : {rgb_dir, cls_dir, ins_dir, clone / "textgt"}) make_dirs(d);
    io::write_file_atomic((clone / "colors.txt").string(), colors_txt());
    io::write_file_atomic((clone / "textgt" / "info.txt").string(), info_txt(seq.tracks()));
    bool wide = seq.tracks().size() > 255;  // values are trackID + 1
    for (int t = 0; t < seq.num_frames(); ++t) {
      auto t0 = Clock::now();
      SynthFrame fr = seq.render(t);
      stats.render_seconds += std::chrono::duration<double>(Clock::now() - t0).count();
      char name[64];
      std::snprintf(name, sizeof name, "rgb_%05d.%s", t, options.png ? "png" : "jpg");
      io::write_image_atomic((rgb_dir / name).string(), fr.rgb, options.png ? png : jpg);
      std::snprintf(name, sizeof name, "classgt_%05d.png", t);
      io::write_image_atomic((cls_dir / name).string(), class_map_to_color(fr.class_map), png);
      cv::Mat ins;
      fr.instance_map.convertTo(ins, wide ? CV_16U : CV_8U);
      std::snprintf(name, sizeof name, "instancegt_%05d.png", t);
      io::write_image_atomic((ins_dir / name).string(), ins, png);
      ++stats.frames;
    }
    ++stats.sequences;
  }
  stats.total_seconds = std::chrono::duration<double>(Clock::now() - t_start).count();
  stats.cpu_seconds = static_cast<double>(std::clock() - c_start) / CLOCKS_PER_SEC;
  return stats;
}

}  // namespace mopt::synth
