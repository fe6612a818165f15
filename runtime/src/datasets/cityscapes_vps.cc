// Cityscapes-VPS (video panoptic segmentation): per split,
// panoptic_video/<video>_<frame>_..._gtFine_color.png (RGB, segment id = R + 256 G + 65536 B, 0
// unlabelled) and, beside the split folders, panoptic_gt_<split>_city_vps.json (COCO panoptic: per
// file its segments' category, 0..18 Cityscapes train ids, and iscrowd). A segment id stays the
// same for an object across the frames of its video.
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <regex>

#include "datasets/listing.h"
#include "datasets/readers.h"
#include "mopt/error.h"

namespace mopt::datasets {

using namespace detail;

namespace {

// The panoptic_video folder and the JSON of `root`: the split folder, its panoptic_video folder, or
// the dataset root (its val split).
std::pair<fs::path, fs::path> vps_paths(const std::string& root) {
  std::error_code ec;
  fs::path split = fs::path(root).lexically_normal();
  if (split.filename().empty()) split = split.parent_path();
  if (split.filename() == "panoptic_video") split = split.parent_path();
  if (!fs::is_directory(split / "panoptic_video", ec) &&
      fs::is_directory(split / "val" / "panoptic_video", ec))
    split = split / "val";
  if (!fs::is_directory(split / "panoptic_video", ec))
    throw Error(root +
                ": no Cityscapes-VPS panoptic_video/ folder (give the split folder, e.g. "
                "cityscapes_vps/val)");
  const fs::path json =
      split.parent_path() / ("panoptic_gt_" + split.filename().string() + "_city_vps.json");
  if (!fs::is_regular_file(json, ec))
    throw Error(json.string() + ": the Cityscapes-VPS annotations of " + split.string() +
                " are missing");
  return {split / "panoptic_video", json};
}

}  // namespace

std::vector<FrameRef> detail::list_cityscapes_vps(const std::string& root, const fs::path&) {
  const auto [dir, json] = vps_paths(root);
  static const std::regex name("^([0-9]{4})_([0-9]{4})_.+\\.png$", std::regex::icase);
  std::vector<FrameRef> refs;
  for (const auto& p : files_with(dir.string(), ".png")) {
    std::smatch m;
    const std::string file = p.filename().string();
    if (!std::regex_match(file, m, name))
      throw Error(p.string() +
                  ": not a Cityscapes-VPS label name (<video>_<frame>_..._gtFine_color.png)");
    refs.push_back({m[1].str(), std::stoll(m[2].str()), p.string(), json.string()});
  }
  return refs;
}

CityscapesVpsAnnotations::CityscapesVpsAnnotations(const std::string& json_path)
    : path_(json_path) {
  std::ifstream in(json_path);
  if (!in) throw Error(json_path + ": cannot open the Cityscapes-VPS annotations");
  nlohmann::json j;
  try {
    in >> j;
    for (const auto& a : j.at("annotations")) {
      std::vector<Segment>& segments = files_[a.at("file_name").get<std::string>()];
      for (const auto& s : a.at("segments_info"))
        segments.push_back({s.at("id").get<int64_t>(), s.at("category_id").get<int>(),
                            s.value("iscrowd", 0) != 0});
    }
  } catch (const nlohmann::json::exception& e) {
    throw Error(json_path + ": not Cityscapes-VPS (COCO panoptic) annotations: " + e.what());
  }
}

PanopticFrame CityscapesVpsAnnotations::read(const std::string& png,
                                             const ClassSet& classes) const {
  const std::string file = fs::path(png).filename().string();
  const auto it = files_.find(file);
  if (it == files_.end()) throw Error(png + ": not listed in " + path_);
  std::unordered_map<int64_t, Segment> segments;
  for (const auto& s : it->second) {
    if (s.category < 0 || s.category >= classes.size())
      throw Error(path_ + ": " + file + ": category " + std::to_string(s.category) +
                  " is not a class of '" + classes.name() + "'");
    segments[s.id] = s;
  }
  const cv::Mat m = imread_checked(png, cv::IMREAD_COLOR);
  PanopticFrame f;
  f.class_map.create(m.size(), CV_8UC1);
  f.track_map.create(m.size(), CV_32SC1);
  for (int y = 0; y < m.rows; ++y) {
    const cv::Vec3b* p = m.ptr<cv::Vec3b>(y);  // B, G, R
    uint8_t* c = f.class_map.ptr<uint8_t>(y);
    int32_t* t = f.track_map.ptr<int32_t>(y);
    for (int x = 0; x < m.cols; ++x) {
      const int64_t id = p[x][2] + 256 * p[x][1] + 65536 * p[x][0];
      c[x] = kVoidClass;
      t[x] = 0;
      if (id == 0) continue;
      const auto s = segments.find(id);
      if (s == segments.end())
        throw Error(png + ": segment id " + std::to_string(id) + " (at " + std::to_string(x) +
                    ", " + std::to_string(y) + ") has no entry in " + path_);
      c[x] = static_cast<uint8_t>(s->second.category);
      if (classes.is_thing(s->second.category) && !s->second.crowd) t[x] = static_cast<int32_t>(id);
    }
  }
  return f;
}

}  // namespace mopt::datasets
