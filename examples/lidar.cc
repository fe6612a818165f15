// Embedding mopt for LiDAR: load a LiDAR graph, run KITTI scans (.bin) as one sequence, print the
// tracks of each scan and write its SemanticKITTI .label next to the output name.
// Usage: mopt_lidar MODEL.mopt OUT_DIR SCAN.bin...
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include "mopt/mopt.h"

namespace {

std::vector<float> read_bin(const std::string& path) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) throw mopt::Error(path + ": cannot open");
  const std::streamoff bytes = in.tellg();
  if (bytes <= 0 || bytes % 16 != 0)
    throw mopt::Error(path + ": not a KITTI scan (16 bytes a point)");
  std::vector<float> v(static_cast<size_t>(bytes / 4));
  in.seekg(0);
  in.read(reinterpret_cast<char*>(v.data()), bytes);
  return v;
}

// SemanticKITTI's raw id of each class name (its learning_map_inv).
uint32_t raw_id(const std::string& name) {
  static const std::map<std::string, uint32_t> ids = {
      {"car", 10},           {"bicycle", 11}, {"motorcycle", 15},  {"truck", 18},
      {"other-vehicle", 20}, {"person", 30},  {"bicyclist", 31},   {"motorcyclist", 32},
      {"road", 40},          {"parking", 44}, {"sidewalk", 48},    {"other-ground", 49},
      {"building", 50},      {"fence", 51},   {"vegetation", 70},  {"trunk", 71},
      {"terrain", 72},       {"pole", 80},    {"traffic-sign", 81}};
  const auto it = ids.find(name);
  return it == ids.end() ? 0 : it->second;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 4) {
    std::fprintf(stderr, "usage: %s MODEL.mopt OUT_DIR SCAN.bin...\n", argv[0]);
    return 2;
  }
  try {
    mopt::Pipeline pipeline(mopt::Model::load(argv[1]));
    const auto& classes = pipeline.model().info().classes;
    for (int i = 3; i < argc; ++i) {
      const std::vector<float> points = read_bin(argv[i]);
      const mopt::LidarFrame f = pipeline.step(mopt::PointCloud(points.data(), points.size() / 4));
      std::map<int, std::pair<int, int64_t>> tracks;  // track -> (class, points)
      std::vector<uint32_t> label(f.point_class.size());
      for (size_t p = 0; p < label.size(); ++p) {
        const int c = f.point_class[p];
        const uint32_t sem = c == mopt::kVoidClass ? 0 : raw_id(classes[c].name);
        label[p] = (static_cast<uint32_t>(f.point_track[p]) << 16) | sem;
        if (f.point_track[p] > 0)
          tracks[f.point_track[p]] = {c, tracks[f.point_track[p]].second + 1};
      }
      std::string stem = argv[i];
      stem = stem.substr(stem.find_last_of('/') + 1);
      stem = stem.substr(0, stem.rfind('.'));
      const std::string out = std::string(argv[2]) + "/" + stem + ".label";
      std::ofstream(out, std::ios::binary)
          .write(reinterpret_cast<const char*>(label.data()),
                 static_cast<std::streamsize>(label.size() * 4));
      const mopt::StepTimings& t = pipeline.last_timings();
      std::printf(
          "%s: %zu points, %zu tracks -> %s (projection %.1f ms, network %.1f ms, "
          "post-ops %.1f ms, kNN %.1f ms)\n",
          argv[i], label.size(), tracks.size(), out.c_str(), t.preprocess_ms, t.network_ms,
          t.postops_ms, t.backproject_ms);
      for (const auto& [id, cp] : tracks)
        std::printf("  track %3d  %-10s %lld points\n", id, classes[cp.first].name.c_str(),
                    static_cast<long long>(cp.second));
    }
  } catch (const mopt::Error& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
  return 0;
}
