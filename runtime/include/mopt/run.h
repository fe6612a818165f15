// The sequence runner behind `mopt run`: every input it takes (image folder, image, video, camera,
// stream, Virtual KITTI 2 scene, folder of sequences; LiDAR: .bin scans, a SemanticKITTI sequence
// or dataset root) through a Pipeline, with the same outputs, names and rules (docs/run.md).
//
//   mopt::RunOptions o;
//   o.input = "frames/";
//   o.output = "out/";  // empty: write nothing, only call back
//   mopt::Runner runner(mopt::Model::load("ptn.mopt"), o);
//   runner.run([](const mopt::RunFrame& f) { use(f.sequence, *f.panoptic); return true; });
//
// Outputs are frame-atomic: a frame's files, its KITTI-MOTS txt lines and its video image are all
// written or none. The runner is not thread-safe; run several runners (one per thread) instead.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "mopt/model.h"
#include "mopt/panoptic.h"
#include "mopt/pipeline.h"

namespace mopt {

struct RunOptions {
  std::string input;   // what `mopt run --input` takes
  std::string output;  // output folder; empty = no files (the callback gets every frame)
  // Labels: camera "mopt" (16-bit PNG), "kitti-mots" (PNG + txt) or "all"; LiDAR graphs write
  // SemanticKITTI .label files ("semantickitti", or "mopt", the default, which means the same).
  std::string format = "mopt";
  std::string video;  // also write the overlays (LiDAR: bird's-eye views), .avi/.mp4
  std::string overlay_format = "auto";  // jpg, png; auto: jpg camera, png LiDAR
  bool overlays = true;             // overlay pictures (LiDAR: range overlay and bird's-eye view)
  bool segments = true;             // segments JSON per frame
  bool overwrite = false;           // write into a used folder, removing the previous run's files
  bool sequence_per_image = false;  // camera: the tracker starts again on every frame
  bool skip_bad_frames = false;     // an unreadable frame is skipped (else the run stops)
  int camera = 0;                   // Virtual KITTI 2 camera
  int64_t max_frames = -1;          // stop after this many frames (or scans), -1 = all
  std::string progress = "none";    // auto, bar, lines or none (on stderr)
  // SIGINT/SIGTERM stop the run after the frame in progress (installed for run()'s duration).
  bool stop_on_signals = false;
  // Notes and warnings (one line each, no newline); stderr when empty.
  std::function<void(const std::string&)> on_message;
  PipelineOptions pipeline;
};

// One frame as it comes out of the run (valid during the callback only).
struct RunFrame {
  std::string sequence;            // the sequence name (output sub-folder when there are several)
  std::string source;              // the frame's file, or "<video>#<index>"
  int64_t number = 0;              // frame or scan number
  std::string stem;                // the stem of its output files
  const cv::Mat* image = nullptr;  // camera: the BGR frame as read
  const PanopticFrame* panoptic = nullptr;     // camera: the result
  const std::vector<float>* points = nullptr;  // LiDAR: x, y, z, remission per point
  const LidarFrame* lidar = nullptr;           // LiDAR: the result
};

struct RunSummary {
  bool lidar = false;
  int64_t frames = 0, skipped = 0;
  double seconds = 0;  // wall time of the run
  int stopped_by = 0;  // the signal that stopped it (SIGINT, SIGTERM), or 0
  bool stopped_by_callback = false;
  double points_per_scan = 0;
  // Means per frame, in milliseconds.
  double preprocess_ms = 0, network_ms = 0, postops_ms = 0, knn_ms = 0, writing_ms = 0;
};

class Runner {
 public:
  // Checks the options, the input and the output folder (a used one needs `overwrite`) before any
  // work; throws mopt::Error naming what is wrong. Creates the output folders.
  Runner(std::shared_ptr<const Model> model, RunOptions options);
  ~Runner();
  Runner(const Runner&) = delete;
  Runner& operator=(const Runner&) = delete;

  // Runs to the end (or max_frames, a stop signal, or `on_frame` returning false) and finalises
  // the outputs. Throws mopt::Error for a frame that cannot be read (unless skip_bad_frames) or
  // written; the frames done before stay whole.
  RunSummary run(const std::function<bool(const RunFrame&)>& on_frame = {});

  // The same a frame at a time, for callers that pull (an iterator): next() runs the next frame
  // (its files written) and fills `frame` (valid until the next call); false at the end, at
  // max_frames or after a stop signal. finish() then finalises the outputs (the video renamed into
  // place) and returns the summary; call it also after stopping early (`stopped_early`: the
  // caller stopped, so no frame at all is not an error). After an exception from next() the
  // outputs are already finalised and finish() returns what was done.
  bool next(RunFrame& frame);
  RunSummary finish(bool stopped_early = false);

  // What the constructor checks of `dir` first, for callers that want to know before loading a
  // model: it is neither `input` nor inside it (nor `input` inside it), a used folder needs
  // `overwrite`, and the folder must be creatable and writable (a folder created here is removed
  // again).
  static void check_output_folder(const std::string& dir, bool overwrite,
                                  const std::string& input = "");

  // The line `mopt run` prints first: model, input kind, frame count, tracker, output.
  std::string describe() const;
  // Frames (scans) to run, or -1 when unknown (some videos).
  int64_t total_frames() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace mopt
