// Embedding mopt's sequence runner: everything `mopt run` takes as input (image folder, video,
// Virtual KITTI 2 scene, SemanticKITTI sequence, ...) through a graph, with `mopt run`'s outputs
// in OUT_DIR, and a callback that counts the tracks seen.
// Usage: mopt_run_sequence MODEL.mopt INPUT OUT_DIR
#include <cstdio>
#include <set>

#include "mopt/mopt.h"

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: %s MODEL.mopt INPUT OUT_DIR\n", argv[0]);
    return 2;
  }
  try {
    mopt::RunOptions options;
    options.input = argv[2];
    options.output = argv[3];
    options.pipeline.num_threads = 2;
    mopt::Runner runner(mopt::Model::load(argv[1]), options);
    std::set<int> tracks;
    const mopt::RunSummary summary = runner.run([&](const mopt::RunFrame& frame) {
      if (frame.panoptic)
        for (const auto& s : frame.panoptic->segments)
          if (s.track_id > 0) tracks.insert(s.track_id);
      if (frame.lidar)
        for (const int32_t t : frame.lidar->point_track)
          if (t > 0) tracks.insert(t);
      return true;  // false would stop the run after this frame
    });
    std::printf("%lld frames, %zu tracks, network %.1f ms a frame\n",
                static_cast<long long>(summary.frames), tracks.size(), summary.network_ms);
  } catch (const mopt::Error& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
  return 0;
}
