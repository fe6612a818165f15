// Virtual KITTI 2 ground truth (classgt RGB + instancegt palette or grey PNGs, colors.txt): list
// and read.
#include <array>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "datasets/listing.h"
#include "datasets/readers.h"
#include "io/image_file.h"
#include "mopt/error.h"
#include "util/text.h"

namespace mopt::datasets {

using namespace detail;

namespace {

uint32_t rgb_key(int r, int g, int b) {
  return (static_cast<uint32_t>(r) << 16) | (static_cast<uint32_t>(g) << 8) |
         static_cast<uint32_t>(b);
}

// Reads the PNG header chunks up to IDAT: colour type and, for palette images, the palette.
struct PngInfo {
  int color_type = -1;
  int bit_depth = 0;
  std::vector<std::array<uint8_t, 3>> palette;
};

PngInfo png_info(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(path + ": cannot open");
  unsigned char sig[8];
  static const unsigned char kSig[8] = {137, 80, 78, 71, 13, 10, 26, 10};
  if (!in.read(reinterpret_cast<char*>(sig), 8) || !std::equal(sig, sig + 8, kSig))
    throw Error(path + ": not a PNG file");
  PngInfo info;
  for (int chunks = 0; chunks < 1000; ++chunks) {
    unsigned char hdr[8];
    if (!in.read(reinterpret_cast<char*>(hdr), 8)) throw Error(path + ": truncated PNG");
    const uint32_t len = (uint32_t{hdr[0]} << 24) | (uint32_t{hdr[1]} << 16) |
                         (uint32_t{hdr[2]} << 8) | uint32_t{hdr[3]};
    const std::string type(reinterpret_cast<char*>(hdr + 4), 4);
    if (type == "IDAT" || type == "IEND") break;
    if (len > (1u << 24)) throw Error(path + ": PNG chunk too large");
    std::vector<unsigned char> data(len + 4);  // + CRC
    if (!in.read(reinterpret_cast<char*>(data.data()), len + 4))
      throw Error(path + ": truncated PNG");
    if (type == "IHDR" && len >= 13) {
      info.bit_depth = data[8];
      info.color_type = data[9];
    } else if (type == "PLTE") {
      for (uint32_t i = 0; i + 2 < len; i += 3)
        info.palette.push_back({data[i], data[i + 1], data[i + 2]});
    }
  }
  if (info.color_type < 0) throw Error(path + ": PNG without an IHDR chunk");
  return info;
}

}  // namespace

std::vector<FrameRef> detail::list_vkitti2(const std::string& root, const fs::path& rootp,
                                           int camera) {
  std::vector<FrameRef> refs;
  const std::string cam = "Camera_" + std::to_string(camera);
  for (const auto& p : files_with(root, ".png")) {
    const std::string name = p.filename().string();
    if (name.rfind("classgt_", 0) != 0) continue;
    // frames/classSegmentation/Camera_N/ (the dataset) or frames/Camera_N/classSegmentation/.
    const fs::path d1 = p.parent_path(), d2 = d1.parent_path();
    fs::path frames_dir, inst;
    const std::string iname = "instancegt_" + name.substr(8);
    if (d1.filename() == cam && d2.filename() == "classSegmentation") {
      frames_dir = d2.parent_path();
      inst = frames_dir / "instanceSegmentation" / cam / iname;
    } else if (d1.filename() == "classSegmentation" && d2.filename() == cam) {
      frames_dir = d2.parent_path();
      inst = frames_dir / cam / "instanceSegmentation" / iname;
    } else {
      continue;
    }
    fs::path var = frames_dir.filename() == "frames" ? frames_dir.parent_path() : frames_dir;
    std::string seq = relative_to(var, rootp).generic_string();
    if (seq == ".") seq.clear();
    refs.push_back({seq, frame_number(p.string()), p.string(), inst.string()});
  }
  if (refs.empty())
    throw Error(root +
                ": no Virtual KITTI 2 frames (<scene>/<variation>/frames/classSegmentation/" + cam +
                "/classgt_*.png) found");
  return refs;
}

ColorMap colors_from_classes(const ClassSet& classes) {
  ColorMap m;
  m[rgb_key(0, 0, 0)] = kVoidClass;
  for (const auto& c : classes.all())
    m[rgb_key(c.rgb[0], c.rgb[1], c.rgb[2])] = static_cast<uint8_t>(c.id);
  return m;
}

ColorMap load_vkitti2_colors(const std::string& colors_txt, const ClassSet& classes) {
  std::ifstream in(colors_txt);
  if (!in) throw Error(colors_txt + ": cannot open");
  ColorMap m;
  std::string line;
  int lineno = 0;
  while (std::getline(in, line)) {
    ++lineno;
    std::istringstream ls(line);
    std::string name;
    int r, g, b;
    if (!(ls >> name)) continue;
    if (lineno == 1 && util::lower_ascii(name) == "category") continue;  // header "Category r g b"
    if (!(ls >> r >> g >> b) || r < 0 || r > 255 || g < 0 || g > 255 || b < 0 || b > 255)
      throw Error(colors_txt + ":" + std::to_string(lineno) + ": expected 'Name r g b'");
    int id = util::lower_ascii(name) == "undefined" ? kVoidClass : classes.find(name);
    if (id < 0)
      throw Error(colors_txt + ":" + std::to_string(lineno) + ": class '" + name +
                  "' is not in the class set '" + classes.name() + "'");
    m[rgb_key(r, g, b)] = static_cast<uint8_t>(id);
  }
  if (m.empty()) throw Error(colors_txt + ": no colours");
  return m;
}

cv::Mat read_index_png(const std::string& path) {
  const PngInfo info = png_info(path);
  if (info.color_type == 3) {
    // OpenCV expands palette images to colour: map each colour back to its (first) palette index.
    const cv::Mat bgr = imread_checked(path, cv::IMREAD_COLOR);
    std::unordered_map<uint32_t, uint16_t> inv;
    for (size_t i = info.palette.size(); i-- > 0;)
      inv[rgb_key(info.palette[i][0], info.palette[i][1], info.palette[i][2])] =
          static_cast<uint16_t>(i);
    cv::Mat idx(bgr.size(), CV_16UC1);
    uint32_t last_key = ~0u;
    uint16_t last_val = 0;
    for (int y = 0; y < bgr.rows; ++y) {
      const cv::Vec3b* s = bgr.ptr<cv::Vec3b>(y);
      uint16_t* d = idx.ptr<uint16_t>(y);
      for (int x = 0; x < bgr.cols; ++x) {
        const uint32_t k = rgb_key(s[x][2], s[x][1], s[x][0]);
        if (k != last_key) {
          auto it = inv.find(k);
          if (it == inv.end()) throw Error(path + ": pixel colour not in the PNG palette");
          last_key = k;
          last_val = it->second;
        }
        d[x] = last_val;
      }
    }
    return idx;
  }
  const cv::Mat m = imread_checked(path, cv::IMREAD_UNCHANGED);
  if (m.channels() != 1 || (m.depth() != CV_8U && m.depth() != CV_16U))
    throw Error(path + ": expected an 8-bit or 16-bit single-channel (or palette) PNG");
  cv::Mat out;
  m.convertTo(out, CV_16U);
  return out;
}

PanopticFrame read_vkitti2(const std::string& class_png, const std::string& instance_png,
                           const ColorMap& colors, const ClassSet& classes) {
  const cv::Mat bgr = imread_checked(class_png, cv::IMREAD_COLOR);
  const cv::Mat inst = read_index_png(instance_png);
  if (inst.size() != bgr.size()) throw Error(instance_png + ": size differs from " + class_png);
  PanopticFrame f;
  f.class_map.create(bgr.size(), CV_8UC1);
  f.track_map.create(bgr.size(), CV_32SC1);
  uint32_t last_key = ~0u;
  uint8_t last_cls = 0;
  for (int y = 0; y < bgr.rows; ++y) {
    const cv::Vec3b* s = bgr.ptr<cv::Vec3b>(y);
    const uint16_t* in = inst.ptr<uint16_t>(y);
    uint8_t* c = f.class_map.ptr<uint8_t>(y);
    int32_t* t = f.track_map.ptr<int32_t>(y);
    for (int x = 0; x < bgr.cols; ++x) {
      const uint32_t k = rgb_key(s[x][2], s[x][1], s[x][0]);
      if (k != last_key) {
        auto it = colors.find(k);
        if (it == colors.end())
          throw Error(class_png + ": colour (" + std::to_string(s[x][2]) + "," +
                      std::to_string(s[x][1]) + "," + std::to_string(s[x][0]) + ") at (" +
                      std::to_string(x) + "," + std::to_string(y) +
                      ") is not a known class colour");
        last_key = k;
        last_cls = it->second;
      }
      c[x] = last_cls;
      // instancegt = trackID + 1, 0 = none: keep it as the track, so 0 stays "no track".
      t[x] = (last_cls != kVoidClass && classes.is_thing(last_cls)) ? in[x] : 0;
    }
  }
  return f;
}

}  // namespace mopt::datasets
