// Embedding mopt for LiDAR: load a LiDAR graph, run KITTI scans (.bin) as one sequence, print the
// tracks of each scan and write its SemanticKITTI .label next to the output name.
// Usage: mopt_lidar MODEL.mopt OUT_DIR SCAN.bin...
#include <cstdio>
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

}  // namespace

int main(int argc, char** argv) {
  if (argc < 4) {
    std::fprintf(stderr, "usage: %s MODEL.mopt OUT_DIR SCAN.bin...\n", argv[0]);
    return 2;
  }
  try {
    mopt::Pipeline pipeline(mopt::Model::load(argv[1]));
    const auto& classes = pipeline.model().info().classes;
    std::vector<std::string> names;
    for (const auto& c : classes) names.push_back(c.name);
    const std::vector<uint16_t> raw_ids = mopt::datasets::semantickitti_raw_ids(names);
    for (int i = 3; i < argc; ++i) {
      const std::vector<float> points = read_bin(argv[i]);
      const mopt::LidarFrame f = pipeline.step(mopt::PointCloud(points.data(), points.size() / 4));
      std::map<int, std::pair<int, int64_t>> tracks;  // track -> (class, points)
      for (size_t p = 0; p < f.point_class.size(); ++p)
        if (f.point_track[p] > 0)
          tracks[f.point_track[p]] = {f.point_class[p], tracks[f.point_track[p]].second + 1};
      std::string stem = argv[i];
      stem = stem.substr(stem.find_last_of('/') + 1);
      stem = stem.substr(0, stem.rfind('.'));
      const std::string out = std::string(argv[2]) + "/" + stem + ".label";
      const std::string label = mopt::datasets::encode_semantickitti_label(
          f.point_class, f.point_track, raw_ids, argv[i]);
      std::ofstream(out, std::ios::binary)
          .write(label.data(), static_cast<std::streamsize>(label.size()));
      const mopt::StepTimings& t = pipeline.last_timings();
      std::printf(
          "%s: %zu points, %zu tracks -> %s (projection %.1f ms, network %.1f ms, "
          "post-ops %.1f ms, kNN %.1f ms)\n",
          argv[i], f.point_class.size(), tracks.size(), out.c_str(), t.preprocess_ms, t.network_ms,
          t.postops_ms, t.knn_ms);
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
