// `mopt synth`: procedural driving sequences in the Virtual KITTI 2 layout, or with --lidar LiDAR
// sequences in the SemanticKITTI layout (docs/synth.md).
#include <algorithm>
#include <cstdio>
#include <memory>
#include <string>

#include "command.h"
#include "mopt/error.h"
#include "synth/synth.h"
#include "synth/synth_lidar.h"

namespace {

std::function<int()> setup_synth(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "synth",
      "Write procedural driving sequences in the Virtual KITTI 2 layout (--lidar: LiDAR scans in "
      "the SemanticKITTI layout)");
  struct Args {
    std::string out;
    std::string size = "1242x375";
    mopt::synth::SynthOptions opt;
    bool no_ego = false;
    bool lidar = false;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--out", a->out, "Output directory (created if missing)")->required();
  cmd->add_option("--sequences", a->opt.sequences, "Number of sequences (Scene01, Scene02, ...)")
      ->capture_default_str();
  cmd->add_option("--frames", a->opt.frames, "Frames per sequence")->capture_default_str();
  cmd->add_option("--seed", a->opt.seed, "Random seed (same seed, same bytes)")
      ->capture_default_str();
  cmd->add_option("--size", a->size, "Image size WIDTHxHEIGHT")->capture_default_str();
  cmd->add_flag("--png", a->opt.png, "Write rgb as lossless PNG instead of JPEG quality 95");
  cmd->add_flag("--no-ego-motion", a->no_ego, "Keep the camera still");
  cmd->add_flag("--lidar", a->lidar,
                "Write 64-beam LiDAR sequences in the SemanticKITTI layout instead (uses "
                "--sequences --frames --seed)");
  return [a, cmd]() {
    if (a->lidar) {
      for (const char* opt : {"--size", "--png", "--no-ego-motion"})
        if (cmd->count(opt) > 0)
          throw mopt::Error(std::string("synth: ") + opt + " does not apply with --lidar");
      mopt::synth::LidarSynthOptions lo;
      lo.sequences = a->opt.sequences;
      lo.frames = a->opt.frames;
      lo.seed = a->opt.seed;
      mopt::synth::LidarSynthStats st = mopt::synth::write_lidar_dataset(a->out, lo);
      std::printf(
          "synth: wrote %d sequences, %d scans (%.0f points/scan) to %s in %.2f s: %.1f scans/s "
          "wall, %.1f scans/s per CPU second, ray casting only %.1f scans/s (%d threads)\n",
          st.sequences, st.scans, static_cast<double>(st.points) / std::max(1, st.scans),
          a->out.c_str(), st.total_seconds, st.scans / std::max(1e-9, st.total_seconds),
          st.scans / std::max(1e-9, st.cpu_seconds), st.scans / std::max(1e-9, st.cast_seconds),
          st.threads);
      return 0;
    }
    cv::Size size = mopt::synth::parse_size(a->size);
    a->opt.width = size.width;
    a->opt.height = size.height;
    a->opt.ego_motion = !a->no_ego;
    mopt::synth::SynthStats st = mopt::synth::write_synthetic_dataset(a->out, a->opt);
    std::printf(
        "synth: wrote %d sequences, %d frames (%dx%d) to %s in %.2f s: %.1f frames/s wall, %.1f "
        "frames/s "
        "per CPU second, render only %.1f frames/s\n",
        st.sequences, st.frames, size.width, size.height, a->out.c_str(), st.total_seconds,
        st.frames / std::max(1e-9, st.total_seconds), st.frames / std::max(1e-9, st.cpu_seconds),
        st.frames / std::max(1e-9, st.render_seconds));
    return 0;
  };
}

}  // namespace

MOPT_REGISTER_COMMAND(setup_synth);
