#include "eval/readers.h"

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <set>
#include <sstream>

#include "eval/rle.h"
#include "io/image_file.h"
#include "mopt/error.h"

namespace fs = std::filesystem;

namespace mopt::eval {

namespace {

std::string lower(std::string s) {
  for (auto& ch : s) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  return s;
}

// The header's size is checked against io::kMaxImagePixels before decoding, truncated files and
// OpenCV exceptions are errors naming the file (io/image_file.h).
cv::Mat imread_checked(const std::string& path, int flags) {
  if (!fs::is_regular_file(path)) throw Error(path + ": file not found");
  return io::read_image(path, flags);
}

// Paths are named relative to the root as written, not through symlinks: fs::relative resolves
// them, so a scene folder that is a link elsewhere would get a "../elsewhere/..." name that no
// prediction has. normal_root() once per listing, relative_to() per file.
fs::path normal_root(const std::string& root) {
  fs::path r = fs::absolute(root).lexically_normal();
  if (!r.has_filename() && r.has_parent_path() && r != r.root_path()) r = r.parent_path();
  return r;
}

fs::path relative_to(const fs::path& p, const fs::path& normal_root) {
  return fs::absolute(p).lexically_normal().lexically_relative(normal_root);
}

std::string seq_for(const fs::path& root, const fs::path& file) {
  const fs::path rel_dir = relative_to(file.parent_path(), root);
  std::string seq = rel_dir.generic_string();
  if (seq == ".") seq.clear();
  if (seq.empty()) {
    // Flat folder: the sequence is the name up to the first '_'.
    const std::string name = file.filename().string();
    const auto us = name.find('_');
    if (us != std::string::npos) seq = name.substr(0, us);
  }
  return seq;
}

// `skip_dirs`: folder names not descended into (mopt run's side outputs next to its label PNGs).
std::vector<fs::path> files_with(const std::string& root, const std::string& ext,
                                 const std::vector<std::string>& skip_dirs = {}) {
  if (!fs::is_directory(root)) throw Error(root + ": not a directory");
  std::vector<fs::path> out;
  for (auto it =
           fs::recursive_directory_iterator(root, fs::directory_options::follow_directory_symlink);
       it != fs::recursive_directory_iterator(); ++it) {
    if (it->is_directory() && std::find(skip_dirs.begin(), skip_dirs.end(),
                                        it->path().filename().string()) != skip_dirs.end()) {
      it.disable_recursion_pending();
      continue;
    }
    if (it->is_regular_file() && lower(it->path().extension().string()) == ext)
      out.push_back(it->path());
  }
  return out;
}

void sort_and_check(std::vector<FrameRef>& refs) {
  std::sort(refs.begin(), refs.end(), [](const FrameRef& a, const FrameRef& b) {
    return a.sequence != b.sequence ? a.sequence < b.sequence : a.frame < b.frame;
  });
  for (size_t i = 1; i < refs.size(); ++i)
    if (refs[i].sequence == refs[i - 1].sequence && refs[i].frame == refs[i - 1].frame)
      throw Error(refs[i - 1].path + " and " + refs[i].path + " are both frame " +
                  std::to_string(refs[i].frame) + " of sequence '" + refs[i].sequence + "'");
}

std::string frame_name(const FrameRef& r) {
  return (r.sequence.empty() ? std::string("") : "'" + r.sequence + "' ") + "frame " +
         std::to_string(r.frame) + " (" + r.path + ")";
}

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

Format parse_format(const std::string& name) {
  if (name == "mopt") return Format::kMopt;
  if (name == "vkitti2") return Format::kVkitti2;
  if (name == "kitti-mots-png" || name == "kitti-mots") return Format::kKittiMotsPng;
  if (name == "kitti-mots-txt") return Format::kKittiMotsTxt;
  if (name == "semantickitti") return Format::kSemanticKitti;
  throw Error("unknown format '" + name +
              "' (mopt, vkitti2, kitti-mots-png, kitti-mots-txt, semantickitti)");
}

std::string format_name(Format f) {
  switch (f) {
    case Format::kMopt:
      return "mopt";
    case Format::kVkitti2:
      return "vkitti2";
    case Format::kKittiMotsPng:
      return "kitti-mots-png";
    case Format::kKittiMotsTxt:
      return "kitti-mots-txt";
    case Format::kSemanticKitti:
      return "semantickitti";
  }
  return "?";
}

Format detect_format(const std::string& root, Format fallback) {
  std::error_code ec;
  if (!fs::is_directory(root, ec)) return fallback;
  // Stops at the first .label file: a Virtual KITTI 2 tree is walked once more at most.
  for (auto it = fs::recursive_directory_iterator(
           root, fs::directory_options::follow_directory_symlink, ec);
       !ec && it != fs::recursive_directory_iterator(); it.increment(ec))
    if (it->is_regular_file(ec) && lower(it->path().extension().string()) == ".label")
      return Format::kSemanticKitti;
  return fallback;
}

int64_t frame_number(const std::string& path) {
  const std::string stem = fs::path(path).stem().string();
  int end = static_cast<int>(stem.size()) - 1;
  while (end >= 0 && !std::isdigit(static_cast<unsigned char>(stem[end]))) --end;
  if (end < 0) throw Error(path + ": no frame number in the file name");
  int begin = end;
  while (begin > 0 && std::isdigit(static_cast<unsigned char>(stem[begin - 1]))) --begin;
  if (end - begin + 1 > 15) throw Error(path + ": frame number too long");
  return std::stoll(stem.substr(begin, end - begin + 1));
}

std::vector<FrameRef> list_frames(Format format, const std::string& root, int camera) {
  std::vector<FrameRef> refs;
  const fs::path rootp = normal_root(root);
  switch (format) {
    case Format::kMopt:
      for (const auto& p : files_with(root, ".png", {"overlay", "segments", "kitti-mots"}))
        refs.push_back({seq_for(rootp, p), frame_number(p.string()), p.string(), ""});
      break;
    case Format::kKittiMotsPng:
      for (const auto& p : files_with(root, ".png"))
        refs.push_back({seq_for(rootp, p), frame_number(p.string()), p.string(), ""});
      break;
    case Format::kSemanticKitti:
      for (const auto& p : files_with(root, ".label")) {
        fs::path dir = relative_to(p.parent_path(), rootp);
        const std::string last = dir.filename().string();
        if (last == "labels" || last == "predictions") dir = dir.parent_path();
        std::string seq = dir.generic_string();
        if (seq == "." || seq == "labels" || seq == "predictions") seq.clear();
        refs.push_back({seq, frame_number(p.string()), p.string(), ""});
      }
      break;
    case Format::kKittiMotsTxt:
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
      break;
    case Format::kVkitti2: {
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
                    ": no Virtual KITTI 2 frames (<scene>/<variation>/frames/classSegmentation/" +
                    cam + "/classgt_*.png) found");
      break;
    }
  }
  sort_and_check(refs);
  return refs;
}

Pairing pair_frames(const std::vector<FrameRef>& gt, const std::vector<FrameRef>& pred,
                    bool missing_empty) {
  Pairing out;
  std::set<std::string> gseqs, pseqs;
  for (const auto& r : gt) gseqs.insert(r.sequence);
  for (const auto& r : pred) pseqs.insert(r.sequence);
  // One GT sequence against one predicted sequence: pair them even if the folder names differ.
  const bool single = gseqs.size() == 1 && pseqs.size() == 1 && *gseqs.begin() != *pseqs.begin();
  if (single)
    out.notes.push_back("pairing the only GT sequence '" + *gseqs.begin() +
                        "' with the only predicted sequence '" + *pseqs.begin() + "'");
  std::map<std::pair<std::string, int64_t>, const FrameRef*> index;
  for (const auto& r : pred) index[{single ? std::string() : r.sequence, r.frame}] = &r;
  std::vector<std::string> missing;
  size_t used = 0;
  for (const auto& g : gt) {
    auto it = index.find({single ? std::string() : g.sequence, g.frame});
    if (it == index.end()) {
      missing.push_back(frame_name(g));
      out.pairs.push_back({&g, nullptr});
    } else {
      out.pairs.push_back({&g, it->second});
      ++used;
    }
  }
  out.missing = static_cast<int64_t>(missing.size());
  out.unpaired_predictions = static_cast<int64_t>(pred.size() - used);
  if (!missing.empty() && !missing_empty) {
    std::string msg = "no prediction for " + std::to_string(missing.size()) + " GT frame(s): ";
    for (size_t i = 0; i < missing.size() && i < 10; ++i) msg += (i ? "; " : "") + missing[i];
    if (missing.size() > 10) msg += "; ...";
    msg += " (use --missing empty to count them as empty predictions)";
    throw Error(msg);
  }
  return out;
}

PanopticFrame void_frame(int rows, int cols) {
  PanopticFrame f;
  f.class_map = cv::Mat(rows, cols, CV_8UC1, cv::Scalar(kVoidClass));
  f.track_map = cv::Mat(rows, cols, CV_32SC1, cv::Scalar(0));
  return f;
}

PanopticFrame read_mopt_png(const std::string& path) {
  const cv::Mat m = imread_checked(path, cv::IMREAD_UNCHANGED);
  if (m.type() != CV_16UC1)
    throw Error(path + ": expected a 16-bit single-channel mopt label PNG (class*1000+track)");
  PanopticFrame f;
  f.class_map.create(m.size(), CV_8UC1);
  f.track_map.create(m.size(), CV_32SC1);
  bool bad = false;
  for (int y = 0; y < m.rows; ++y) {
    const uint16_t* s = m.ptr<uint16_t>(y);
    uint8_t* c = f.class_map.ptr<uint8_t>(y);
    int32_t* t = f.track_map.ptr<int32_t>(y);
    for (int x = 0; x < m.cols; ++x) {
      const uint32_t v = s[x];
      if (v == 65535) {
        c[x] = kVoidClass;
        t[x] = 0;
      } else {
        const uint32_t cls = v / 1000;
        bad |= cls >= kVoidClass;
        c[x] = static_cast<uint8_t>(cls);
        t[x] = static_cast<int32_t>(v % 1000);
      }
    }
  }
  if (bad) throw Error(path + ": label value with class id >= 255 (only 65535 may mark void)");
  return f;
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
    if (lineno == 1 && lower(name) == "category") continue;  // header "Category r g b"
    if (!(ls >> r >> g >> b) || r < 0 || r > 255 || g < 0 || g > 255 || b < 0 || b > 255)
      throw Error(colors_txt + ":" + std::to_string(lineno) + ": expected 'Name r g b'");
    int id = lower(name) == "undefined" ? kVoidClass : classes.find(name);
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

LabelMap builtin_semantickitti_map() {
  LabelMap m(65536, kVoidClass);
  const std::vector<std::pair<int, int>> table = {
      {40, 0},  {60, 0},   {44, 1},  {48, 2},   {49, 3},  {50, 4},   {51, 5},   {70, 6},
      {71, 7},  {72, 8},   {80, 9},  {81, 10},  {10, 11}, {252, 11}, {11, 12},  {15, 13},
      {18, 14}, {258, 14}, {13, 15}, {16, 15},  {20, 15}, {256, 15}, {257, 15}, {259, 15},
      {30, 16}, {254, 16}, {31, 17}, {253, 17}, {32, 18}, {255, 18}};
  for (const auto& [raw, cls] : table) m[raw] = static_cast<uint8_t>(cls);
  return m;
}

LabelMap load_label_map(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw Error(path + ": cannot open the label map");
  nlohmann::json j;
  try {
    in >> j;
  } catch (const nlohmann::json::exception& e) {
    throw Error(path + ": not valid JSON: " + e.what());
  }
  const nlohmann::json& obj = j.contains("learning_map") ? j["learning_map"] : j;
  if (!obj.is_object()) throw Error(path + ": expected an object {\"raw id\": class id}");
  LabelMap m(65536, kVoidClass);
  for (const auto& [k, v] : obj.items()) {
    int raw = -1, cls = -1;
    try {
      raw = std::stoi(k);
      cls = v.get<int>();
    } catch (...) {
      throw Error(path + ": entry '" + k + "' is not 'raw id': class id");
    }
    if (raw < 0 || raw > 65535 || cls < 0 || cls > 255)
      throw Error(path + ": entry '" + k + "' out of range (raw 0..65535, class 0..255)");
    m[raw] = static_cast<uint8_t>(cls);
  }
  return m;
}

PanopticFrame read_semantickitti_label(const std::string& path, const LabelMap& map,
                                       const ClassSet* gt_classes) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) throw Error(path + ": cannot open");
  const std::streamoff bytes = in.tellg();
  if (bytes < 0) throw Error(path + ": cannot determine the file size");
  if (bytes % 4 != 0) throw Error(path + ": size is not a multiple of 4 bytes (uint32 per point)");
  // Checked before allocating: a wrong file (or a broken link to a huge one) must not take all
  // memory, and the count must fit the int columns of a cv::Mat.
  if (bytes / 4 > kMaxLabelPoints)
    throw Error(path + ": " + std::to_string(bytes / 4) + " points is more than the 2^27 (" +
                std::to_string(kMaxLabelPoints) + ") a .label file may hold; not a scan's labels?");
  const int n = static_cast<int>(bytes / 4);
  std::vector<uint32_t> labels(n);
  in.seekg(0);
  if (n > 0 && !in.read(reinterpret_cast<char*>(labels.data()), bytes))
    throw Error(path + ": read failed");
  PanopticFrame f;
  f.class_map.create(1, std::max(n, 1), CV_8UC1);
  f.track_map.create(1, std::max(n, 1), CV_32SC1);
  if (n == 0) {
    f.class_map.setTo(kVoidClass);
    f.track_map.setTo(0);
  }
  uint8_t* c = f.class_map.ptr<uint8_t>(0);
  int32_t* t = f.track_map.ptr<int32_t>(0);
  if (!gt_classes) {
    for (int i = 0; i < n; ++i) {
      c[i] = map[labels[i] & 0xFFFFu];
      t[i] = static_cast<int32_t>(labels[i] >> 16);
    }
    return f;
  }
  // Ground truth: instance ids are unique only within a class, so a track is (class, instance),
  // packed as (class << 16) | instance (< 2^24 for any class id < 256). Stuff, void and instance 0
  // get no track.
  bool thing[256];
  for (int k = 0; k < 256; ++k) thing[k] = k < gt_classes->size() && gt_classes->is_thing(k);
  for (int i = 0; i < n; ++i) {
    const uint8_t cls = map[labels[i] & 0xFFFFu];
    const uint32_t inst = labels[i] >> 16;
    c[i] = cls;
    t[i] = (thing[cls] && inst) ? static_cast<int32_t>((uint32_t{cls} << 16) | inst) : 0;
  }
  return f;
}

}  // namespace mopt::eval
