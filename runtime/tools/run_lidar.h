// `mopt run` on LiDAR scans (a LiDAR graph): SemanticKITTI .label per scan, range-image overlay,
// bird's-eye view, segments JSON and a video of the bird's-eye view (docs/lidar.md).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "mopt/model.h"
#include "run_outputs.h"

namespace mopt::tools {

struct RunArgs {
  std::string model, input, output, video, format = "mopt", tracker = "embedding";
  std::string on_error = "stop", resize = "letterbox", progress = "auto";
  std::string overlay_format = "auto", preset;
  std::vector<std::string> params;
  int threads = 0, camera = 0;
  int64_t max_frames = -1;
  bool no_overlay = false, no_segments = false, reference = false, overwrite = false;
  bool no_verify_weights = false, sequence_per_image = false, no_winograd = false;
};

// "embedding tracker" or "embedding tracker, preset paper", for the run's first line.
inline std::string tracker_text(const RunArgs& a) {
  return a.tracker + " tracker" + (a.preset.empty() ? "" : ", preset " + a.preset);
}

// Runs the already loaded LiDAR `model` over the scans of a.input. Returns the exit code (128 +
// the signal when SIGINT/SIGTERM stopped it). `dirs` records the folders it creates.
int run_lidar(const RunArgs& a, std::shared_ptr<const Model> model, OutputDirs& dirs);

}  // namespace mopt::tools
