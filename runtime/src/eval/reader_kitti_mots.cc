// KITTI-MOTS labels, as PNGs (16-bit class*1000 + instance) and as txt files (one line per
// object and frame, RLE masks): list and read.
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <set>
#include <sstream>

#include "eval/readers.h"
#include "eval/readers_internal.h"
#include "eval/rle.h"
#include "io/image_file.h"
#include "mopt/error.h"

namespace mopt::eval {

using namespace detail;

std::vector<FrameRef> detail::list_kitti_mots_png(const std::string& root, const fs::path& rootp) {
  std::vector<FrameRef> refs;
  for (const auto& p : files_with(root, ".png"))
    refs.push_back({seq_for(rootp, p), frame_number(p.string()), p.string(), ""});
  return refs;
}

std::vector<FrameRef> detail::list_kitti_mots_txt(const std::string& root, const fs::path& rootp) {
  std::vector<FrameRef> refs;
  for (const auto& p : files_with(root, ".txt")) {
    std::ifstream in(p);
    std::set<int64_t> frames;
    std::string line;
    int lineno = 0;
    while (std::getline(in, line)) {
      ++lineno;
      std::istringstream ls(line);
      int64_t t;
      if (!(ls >> t)) {
        if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
        throw Error(p.string() + ":" + std::to_string(lineno) + ": expected a frame number");
      }
      frames.insert(t);
    }
    const std::string seq = relative_to(p, rootp).replace_extension("").generic_string();
    for (int64_t t : frames) refs.push_back({seq, t, p.string(), ""});
  }
  return refs;
}

PanopticFrame read_kitti_mots_png(const std::string& path) {
  const cv::Mat m = imread_checked(path, cv::IMREAD_UNCHANGED);
  if (m.type() != CV_16UC1) throw Error(path + ": expected a 16-bit single-channel KITTI-MOTS PNG");
  PanopticFrame f;
  f.class_map.create(m.size(), CV_8UC1);
  f.track_map.create(m.size(), CV_32SC1);
  for (int y = 0; y < m.rows; ++y) {
    const uint16_t* s = m.ptr<uint16_t>(y);
    uint8_t* c = f.class_map.ptr<uint8_t>(y);
    int32_t* t = f.track_map.ptr<int32_t>(y);
    for (int x = 0; x < m.cols; ++x) {
      const uint32_t v = s[x];
      if (v == 10000) {
        c[x] = kVoidClass;
        t[x] = 0;
      } else if (v == 0) {
        c[x] = 0;
        t[x] = 0;
      } else {
        if (v / 1000 >= kVoidClass)
          throw Error(path + ": bad KITTI-MOTS value " + std::to_string(v));
        c[x] = static_cast<uint8_t>(v / 1000);
        t[x] = static_cast<int32_t>(v % 1000) + 1;
      }
    }
  }
  return f;
}

PanopticFrame empty_kitti_mots_frame(int height, int width) {
  PanopticFrame f;
  f.class_map = cv::Mat(height, width, CV_8UC1, cv::Scalar(0));
  f.track_map = cv::Mat(height, width, CV_32SC1, cv::Scalar(0));
  return f;
}

KittiMotsTxt::KittiMotsTxt(const std::string& path) : path_(path) {
  std::ifstream in(path);
  if (!in) throw Error(path + ": cannot open");
  std::string line;
  int lineno = 0;
  while (std::getline(in, line)) {
    ++lineno;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    std::istringstream ls(line);
    int64_t t;
    if (!(ls >> t)) throw Error(path + ":" + std::to_string(lineno) + ": expected a frame number");
    lines_[t].emplace_back(lineno, line);
  }
}

std::vector<int64_t> KittiMotsTxt::frames() const {
  std::vector<int64_t> out;
  for (const auto& [t, l] : lines_) out.push_back(t);
  return out;
}

PanopticFrame KittiMotsTxt::frame(int64_t t, int height, int width) const {
  auto lt = lines_.find(t);
  if (lt == lines_.end()) return empty_kitti_mots_frame(height, width);
  PanopticFrame f;
  for (const auto& [lineno, line] : lt->second) {
    const std::string where = path_ + ":" + std::to_string(lineno);
    std::istringstream ls(line);
    int64_t tt, obj;
    int cls, h, w;
    std::string rle;
    if (!(ls >> tt >> obj >> cls >> h >> w >> rle))
      throw Error(where + ": expected 'frame obj_id class_id height width rle'");
    // Before anything is allocated: "5 1001 1 100000 100000 0" asked for 10 GB of class map.
    io::check_image_size(w, h, where);
    if (f.class_map.empty()) f = empty_kitti_mots_frame(h, w);
    if (f.class_map.rows != h || f.class_map.cols != w)
      throw Error(where + ": image size differs from the earlier lines of frame " +
                  std::to_string(t));
    const cv::Mat mask = rle_decode(rle, h, w, where);
    const bool ignore = obj == 10000 || cls == 10;
    if (!ignore && (cls <= 0 || cls >= kVoidClass || obj < 0))
      throw Error(where + ": bad class id " + std::to_string(cls));
    const uint8_t c = ignore ? kVoidClass : static_cast<uint8_t>(cls);
    const int32_t track = ignore ? 0 : static_cast<int32_t>(obj % 1000) + 1;
    for (int y = 0; y < h; ++y) {
      const uint8_t* mk = mask.ptr<uint8_t>(y);
      uint8_t* cm = f.class_map.ptr<uint8_t>(y);
      int32_t* tm = f.track_map.ptr<int32_t>(y);
      for (int x = 0; x < w; ++x) {
        if (!mk[x]) continue;
        if (cm[x] != 0 || tm[x] != 0) throw Error(where + ": mask overlaps an earlier object");
        cm[x] = c;
        tm[x] = track;
      }
    }
  }
  return f;
}

std::map<int64_t, PanopticFrame> read_kitti_mots_txt(const std::string& path) {
  KittiMotsTxt txt(path);
  std::map<int64_t, PanopticFrame> out;
  for (int64_t t : txt.frames()) out.emplace(t, txt.frame(t, 0, 0));
  return out;
}

}  // namespace mopt::eval
