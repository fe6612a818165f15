// The datasets' common part: formats, listing (each format's list function is in its own
// <format>.cc) and frame numbers.
#include <algorithm>
#include <cctype>
#include <filesystem>

#include "datasets/listing.h"
#include "datasets/readers.h"
#include "io/image_file.h"
#include "mopt/error.h"
#include "util/text.h"

namespace mopt::datasets {

namespace detail {

cv::Mat imread_checked(const std::string& path, int flags) {
  if (!fs::is_regular_file(path)) throw Error(path + ": file not found");
  return io::read_image(path, flags);
}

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

std::vector<fs::path> files_with(const std::string& root, const std::string& ext,
                                 const std::vector<std::string>& skip_dirs) {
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
    if (it->is_regular_file() && util::lower_ascii(it->path().extension().string()) == ext)
      out.push_back(it->path());
  }
  return out;
}

}  // namespace detail

using namespace detail;

namespace {

void sort_and_check(std::vector<FrameRef>& refs) {
  std::sort(refs.begin(), refs.end(), [](const FrameRef& a, const FrameRef& b) {
    return a.sequence != b.sequence ? a.sequence < b.sequence : a.frame < b.frame;
  });
  for (size_t i = 1; i < refs.size(); ++i)
    if (refs[i].sequence == refs[i - 1].sequence && refs[i].frame == refs[i - 1].frame)
      throw Error(refs[i - 1].path + " and " + refs[i].path + " are both frame " +
                  std::to_string(refs[i].frame) + " of sequence '" + refs[i].sequence + "'");
}

}  // namespace

Format parse_format(const std::string& name) {
  if (name == "mopt") return Format::kMopt;
  if (name == "vkitti2") return Format::kVkitti2;
  if (name == "kitti-mots-png" || name == "kitti-mots") return Format::kKittiMotsPng;
  if (name == "kitti-mots-txt") return Format::kKittiMotsTxt;
  if (name == "semantickitti") return Format::kSemanticKitti;
  if (name == "kitti-step") return Format::kKittiStep;
  if (name == "cityscapes-vps") return Format::kCityscapesVps;
  throw Error("unknown format '" + name +
              "' (mopt, vkitti2, kitti-mots-png, kitti-mots-txt, semantickitti, kitti-step, "
              "cityscapes-vps)");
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
    case Format::kKittiStep:
      return "kitti-step";
    case Format::kCityscapesVps:
      return "cityscapes-vps";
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
    if (it->is_regular_file(ec) && util::lower_ascii(it->path().extension().string()) == ".label")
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
  const fs::path rootp = normal_root(root);
  std::vector<FrameRef> refs;
  switch (format) {
    case Format::kMopt:
      refs = list_mopt(root, rootp);
      break;
    case Format::kVkitti2:
      refs = list_vkitti2(root, rootp, camera);
      break;
    case Format::kKittiMotsPng:
      refs = list_kitti_mots_png(root, rootp);
      break;
    case Format::kKittiMotsTxt:
      refs = list_kitti_mots_txt(root, rootp);
      break;
    case Format::kSemanticKitti:
      refs = list_semantickitti(root, rootp);
      break;
    case Format::kKittiStep:
      refs = list_kitti_step(root, rootp);
      break;
    case Format::kCityscapesVps:
      refs = list_cityscapes_vps(root, rootp);
      break;
  }
  sort_and_check(refs);
  return refs;
}

PanopticFrame void_frame(int rows, int cols) {
  PanopticFrame f;
  f.class_map = cv::Mat(rows, cols, CV_8UC1, cv::Scalar(kVoidClass));
  f.track_map = cv::Mat(rows, cols, CV_32SC1, cv::Scalar(0));
  return f;
}

}  // namespace mopt::datasets
