// `mopt run MODEL --input PATH --output DIR`: runs the Pipeline over an image folder, one image, a
// video or a Virtual KITTI 2 scene and writes labels, overlays, segments and a video (docs/run.md).
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <string>
#include <vector>

#include "command.h"
#include "progress.h"
#include "run_lidar.h"
#include "eval/rle.h"
#include "io/frame_source.h"
#include "io/scan_source.h"
#include "io/writers.h"
#include "mopt/error.h"
#include "mopt/pipeline.h"
#include "mopt/session.h"

namespace fs = std::filesystem;

namespace {

using Clock = std::chrono::steady_clock;
using mopt::tools::Progress;

using mopt::tools::RunArgs;

std::string frame_stem(int64_t number) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%06lld", static_cast<long long>(number));
  return buf;
}

int run_run(const RunArgs& a) {
  // A folder that cannot be written is an error before any work, the model's loading included.
  mopt::io::check_writable_dir(a.output);
  mopt::LoadOptions lo;
  lo.reference_kernels = a.reference;
  auto model = mopt::Model::load(a.model, lo);
  if (model->info().modality == mopt::Modality::Lidar) {
    if (!mopt::io::is_scan_input(a.input)) {
      auto source = mopt::io::open_source(a.input, a.camera);
      throw mopt::Error(a.model + " is a LiDAR graph (5-channel range-image input); " + a.input +
                        " is a " + mopt::io::source_kind_name(source->kind()) +
                        " of camera images, which it cannot take (it takes LiDAR scans: .bin files)");
    }
    return mopt::tools::run_lidar(a, model);
  }
  if (mopt::io::is_scan_input(a.input))
    throw mopt::Error(a.input + " holds LiDAR scans (.bin); " + a.model +
                      " is a camera graph (run a LiDAR graph, e.g. one exported with "
                      "--classes semantickitti)");
  if (a.format != "mopt" && a.format != "kitti-mots" && a.format != "all")
    throw mopt::Error("--format must be mopt, kitti-mots or all, not '" + a.format + "'");
  if (a.on_error != "stop" && a.on_error != "skip")
    throw mopt::Error("--on-error must be stop or skip, not '" + a.on_error + "'");
  if (a.size_mismatch != "resize" && a.size_mismatch != "error")
    throw mopt::Error("--size-mismatch must be resize or error, not '" + a.size_mismatch + "'");
  int video_fourcc = 0;
  if (!a.video.empty()) {
    std::string ext = fs::path(a.video).extension().string();
    for (auto& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    if (ext == ".avi")
      video_fourcc = cv::VideoWriter::fourcc('M', 'J', 'P', 'G');
    else if (ext == ".mp4")
      video_fourcc = cv::VideoWriter::fourcc('m', 'p', '4', 'v');
    else
      throw mopt::Error(a.video + ": --video must end in .avi (MJPG) or .mp4 (mp4v)");
  }
  const mopt::TrackerKind tracker = mopt::parse_tracker_kind(a.tracker);
  const bool write_mopt = a.format != "kitti-mots", write_kitti = a.format != "mopt";

  // Output folders first: a folder that cannot be written is an error before any work.
  const fs::path out(a.output);
  mopt::io::check_writable_dir(out.string());
  if (!a.no_overlay) mopt::io::check_writable_dir((out / "overlay").string());
  if (!a.no_segments) mopt::io::check_writable_dir((out / "segments").string());
  if (write_kitti) mopt::io::check_writable_dir((out / "kitti-mots").string());
  if (!a.video.empty()) {
    const fs::path vdir = fs::path(a.video).parent_path();
    mopt::io::check_writable_dir(vdir.empty() ? "." : vdir.string());
  }

  auto source = mopt::io::open_source(a.input, a.camera);
  const mopt::ModelInfo& info = model->info();
  mopt::PipelineOptions po;
  po.num_threads = a.threads;
  po.tracker = tracker;
  po.overrides = a.params;
  po.size_policy = a.size_mismatch == "resize" ? mopt::SizePolicy::Resize : mopt::SizePolicy::Error;
  mopt::Pipeline pipeline(model, po);

  std::vector<std::string> names;
  std::vector<bool> things;
  std::vector<std::array<uint8_t, 3>> colours;
  for (const auto& c : info.classes) {
    names.push_back(c.name);
    things.push_back(c.is_thing);
    colours.push_back({c.r, c.g, c.b});
  }
  const std::vector<int> kitti_class = mopt::io::kitti_mots_classes(names, things);
  std::string seq_file = source->sequence();
  for (auto& ch : seq_file)
    if (ch == '/' || ch == '\\' || ch == ' ') ch = '_';
  if (seq_file.empty()) seq_file = "sequence";
  if (write_kitti) mopt::io::check_writable_dir((out / "kitti-mots" / seq_file).string());
  std::string kitti_txt;

  cv::VideoWriter video;
  std::string video_tmp;
  double video_fps = 10;
  if (source->kind() == mopt::io::SourceKind::Video) {
    cv::VideoCapture probe(a.input);
    const double f = probe.get(cv::CAP_PROP_FPS);
    if (f > 0 && f < 1000) video_fps = f;
  }

  const int64_t total = a.max_frames >= 0 && (source->size() < 0 || a.max_frames < source->size())
                            ? a.max_frames
                            : source->size();
  std::fprintf(stderr, "mopt run: %s, %s %s (%s frames), %s tracker, output %s\n", a.model.c_str(),
               mopt::io::source_kind_name(source->kind()), a.input.c_str(),
               total >= 0 ? std::to_string(total).c_str() : "?", a.tracker.c_str(),
               a.output.c_str());
  Progress progress(a.progress, total);
  int64_t done = 0, skipped = 0;
  double sum_pre = 0, sum_net = 0, sum_post = 0, sum_write = 0;
  bool warned_size = false;
  const auto t_start = Clock::now();
  mopt::io::SourceFrame sf;
  while ((a.max_frames < 0 || done + skipped < a.max_frames) && source->next(sf)) {
    if (!sf.error.empty()) {
      if (a.on_error == "stop")
        throw mopt::Error(sf.error + " (use --on-error skip to skip such frames)");
      progress.message("mopt run: warning: " + sf.error + "; skipped");
      ++skipped;
      continue;
    }
    if (!warned_size && (sf.bgr.rows != pipeline.height() || sf.bgr.cols != pipeline.width())) {
      if (a.size_mismatch == "error")
        throw mopt::Error(sf.name + ": " + std::to_string(sf.bgr.cols) + "x" +
                          std::to_string(sf.bgr.rows) + " is not the model's input size " +
                          std::to_string(pipeline.width()) + "x" +
                          std::to_string(pipeline.height()));
      progress.message(
          "mopt run: warning: " + sf.name + " is " + std::to_string(sf.bgr.cols) + "x" +
          std::to_string(sf.bgr.rows) + ", not the model's " + std::to_string(pipeline.width()) +
          "x" + std::to_string(pipeline.height()) +
          ": frames of another size are resized to it, and the outputs back to the frame's size");
      warned_size = true;
    }
    const mopt::PanopticFrame frame = pipeline.step(sf.bgr);
    const mopt::StepTimings& t = pipeline.last_timings();
    sum_pre += t.preprocess_ms;
    sum_net += t.network_ms;
    sum_post += t.postops_ms;

    const auto tw = Clock::now();
    const std::string stem = frame_stem(sf.number);
    if (write_mopt)
      mopt::io::write_image_atomic((out / (stem + ".png")).string(),
                                   mopt::io::encode_mopt_label(frame, sf.name));
    if (write_kitti) {
      mopt::io::write_image_atomic((out / "kitti-mots" / seq_file / (stem + ".png")).string(),
                                   mopt::io::encode_kitti_mots_png(frame, kitti_class, sf.name));
      cv::Mat mask;
      for (const auto& s : frame.segments) {
        if (!s.is_thing || s.track_id <= 0 || s.area <= 0) continue;
        if (s.class_id < 0 || s.class_id >= static_cast<int>(kitti_class.size())) continue;
        cv::compare(frame.track_map, cv::Scalar(s.track_id), mask, cv::CMP_EQ);
        kitti_txt +=
            std::to_string(sf.number) + " " +
            std::to_string(kitti_class[s.class_id] * 1000 + s.track_id) + " " +
            std::to_string(kitti_class[s.class_id]) + " " + std::to_string(frame.class_map.rows) +
            " " + std::to_string(frame.class_map.cols) + " " + mopt::eval::rle_encode(mask) + "\n";
      }
    }
    if (!a.no_segments) {
      mopt::io::SegmentsInfo si{sf.number, sf.name, names};
      mopt::io::write_file_atomic((out / "segments" / (stem + ".json")).string(),
                                  mopt::io::segments_json(frame, si));
    }
    if (!a.no_overlay || video_fourcc) {
      const cv::Mat overlay = mopt::io::render_overlay(sf.bgr, frame, colours);
      if (!a.no_overlay)
        mopt::io::write_image_atomic((out / "overlay" / (stem + ".png")).string(), overlay);
      if (video_fourcc) {
        if (!video.isOpened()) {
          const fs::path vp(a.video);
          video_tmp =
              (vp.parent_path() / (vp.stem().string() + ".tmp" + vp.extension().string())).string();
          if (!video.open(video_tmp, video_fourcc, video_fps, overlay.size()))
            throw mopt::Error(a.video + ": OpenCV cannot write this video (fourcc " +
                              (fs::path(a.video).extension() == ".avi" ? "MJPG" : "mp4v") +
                              "); try an .avi file");
        }
        video.write(overlay);
      }
    }
    sum_write += std::chrono::duration<double, std::milli>(Clock::now() - tw).count();
    ++done;
    progress.update(done + skipped, false);
  }
  progress.update(done + skipped, true);
  if (write_kitti)
    mopt::io::write_file_atomic((out / "kitti-mots" / (seq_file + ".txt")).string(), kitti_txt);
  if (video.isOpened()) {
    video.release();
    std::error_code ec;
    fs::rename(video_tmp, a.video, ec);
    if (ec) throw mopt::Error(a.video + ": cannot rename " + video_tmp + ": " + ec.message());
  }
  const double total_s = std::chrono::duration<double>(Clock::now() - t_start).count();
  if (done == 0) throw mopt::Error(a.input + ": no frame could be processed");
  const double n = static_cast<double>(done);
  std::printf(
      "mopt run: %lld frames (%lld skipped) in %.2f s, %.2f fps\n"
      "  mean per frame: network %.2f ms, post-ops %.2f ms, preprocess %.2f ms, writing %.2f ms\n",
      static_cast<long long>(done), static_cast<long long>(skipped), total_s, n / total_s,
      sum_net / n, sum_post / n, sum_pre / n, sum_write / n);
  return 0;
}

std::function<int()> setup_run(CLI::App& app) {
  auto a = std::make_shared<RunArgs>();
  auto* cmd = app.add_subcommand(
      "run",
      "Run a PanopticTrackNet graph over an image folder, an image, a video or a Virtual KITTI 2 "
      "scene (panoptic label PNGs, overlays, segment JSON, a video; docs/run.md), or a LiDAR "
      "graph over KITTI scans (SemanticKITTI .label per scan, range-image overlay, bird's-eye "
      "view; docs/lidar.md)");
  cmd->add_option("model", a->model, "graph file (.mopt)")->required();
  cmd->add_option("--input,-i", a->input,
                  "image folder (natural order), image, video file, or Virtual KITTI 2 scene "
                  "(<scene>/<variation> with frames/rgb/Camera_N/rgb_*.jpg); LiDAR graphs: a "
                  "SemanticKITTI sequence (sequences/08 with velodyne/), a dataset root with "
                  "sequences/, a folder of .bin scans or one .bin")
      ->required();
  cmd->add_option("--output,-o", a->output, "output folder (created if missing)")->required();
  cmd->add_option("--format", a->format,
                  "labels: mopt (16-bit PNG, class*1000+track, 65535 void), kitti-mots (PNG + "
                  "txt in OUT/kitti-mots/), or all; LiDAR graphs write SemanticKITTI .label files "
                  "(OUT/sequences/NN/predictions/)")
      ->capture_default_str();
  cmd->add_option("--video", a->video, "also write the overlays as a video (.avi MJPG, .mp4 mp4v)");
  cmd->add_option("--tracker", a->tracker, "embedding or mask-iou")->capture_default_str();
  cmd->add_option("--param", a->params,
                  "post-op override key=value (u_s, u_p, u_a, n_t, distance_gate, overlap_thr, "
                  "mask_logit_scale, min_iou, box_iou_weight); repeatable");
  cmd->add_option("--threads", a->threads, "kernel threads (default: all cores)");
  cmd->add_option("--on-error", a->on_error, "an unreadable frame: stop or skip")
      ->capture_default_str();
  cmd->add_option("--size-mismatch", a->size_mismatch,
                  "a frame not of the model's size: resize (to the model's size, with a warning) "
                  "or error")
      ->capture_default_str();
  cmd->add_option("--camera", a->camera, "Virtual KITTI 2 camera (default 0)");
  cmd->add_option("--max-frames", a->max_frames, "stop after this many frames");
  cmd->add_option("--progress", a->progress, "auto, bar, lines or none")->capture_default_str();
  cmd->add_flag("--no-overlay", a->no_overlay, "do not write overlay PNGs (LiDAR: nor bird's-eye views)");
  cmd->add_flag("--no-segments", a->no_segments, "do not write segment JSON files");
  cmd->add_flag("--reference-kernels", a->reference, "use the reference kernels (slow; testing)");
  return [a]() { return run_run(*a); };
}

}  // namespace

MOPT_REGISTER_COMMAND(setup_run);
