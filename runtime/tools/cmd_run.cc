// `mopt run MODEL --input PATH --output DIR`: runs the Pipeline over an image folder, one image, a
// video or a Virtual KITTI 2 scene and writes labels, overlays, segments and a video (docs/run.md).
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <string>
#include <vector>

#include "command.h"
#include "eval/rle.h"
#include "io/frame_source.h"
#include "io/scan_source.h"
#include "io/writers.h"
#include "mopt/error.h"
#include "mopt/pipeline.h"
#include "mopt/session.h"
#include "progress.h"
#include "run_lidar.h"
#include "run_outputs.h"

namespace fs = std::filesystem;

namespace {

using Clock = std::chrono::steady_clock;
using mopt::tools::Progress;
using mopt::tools::RunArgs;

using mopt::tools::OutputDirs;
using mopt::tools::PreviousOutputs;
using mopt::tools::RunWriter;
using mopt::tools::StopSignals;

// The encoding of overlays: JPEG (quality 90) by default for camera frames, PNG on request.
struct OverlayFormat {
  std::string ext;
  std::vector<int> params;
};
OverlayFormat overlay_format(const std::string& name) {
  if (name == "auto" || name == "jpg" || name == "jpeg")
    return {".jpg", {cv::IMWRITE_JPEG_QUALITY, 90}};
  if (name == "png") return {".png", {}};
  throw mopt::Error("--overlay-format must be jpg or png, not '" + name + "'");
}

int run_camera(const RunArgs& a, const mopt::Model& model, mopt::Pipeline& pipeline,
               mopt::io::FrameSource& source, OutputDirs& dirs);

int run_run(const RunArgs& a) {
  StopSignals signals;
  // Declared first, so destroyed last: the folders this run made go again if they stay empty.
  OutputDirs dirs;
  // A used folder, or one that cannot be written, is an error before any work, the model's
  // loading included.
  OutputDirs::refuse_non_empty(a.output, a.overwrite);
  dirs.make(a.output);
  mopt::LoadOptions lo;
  lo.reference_kernels = a.reference;
  lo.verify_weights = !a.no_verify_weights;
  lo.winograd = !a.no_winograd;
  auto model = mopt::Model::load(a.model, lo);
  if (model->info().modality == mopt::Modality::Lidar) {
    if (!mopt::io::is_scan_input(a.input)) {
      auto source = mopt::io::open_source(a.input, a.camera);
      throw mopt::Error(
          a.model + " is a LiDAR graph (5-channel range-image input); " + a.input + " is a " +
          mopt::io::source_kind_name(source->kind()) +
          " of camera images, which it cannot take (it takes LiDAR scans: .bin files)");
    }
    return mopt::tools::run_lidar(a, model, dirs);
  }
  if (mopt::io::is_scan_input(a.input))
    throw mopt::Error(a.input + " holds LiDAR scans (.bin); " + a.model +
                      " is a camera graph (run a LiDAR graph, e.g. one exported with "
                      "--classes semantickitti)");
  if (a.format != "mopt" && a.format != "kitti-mots" && a.format != "all")
    throw mopt::Error("--format must be mopt, kitti-mots or all, not '" + a.format + "'");
  if (a.on_error != "stop" && a.on_error != "skip")
    throw mopt::Error("--on-error must be stop or skip, not '" + a.on_error + "'");
  const mopt::SizePolicy size_policy = mopt::parse_size_policy(a.resize);
  overlay_format(a.overlay_format);  // checked before any work
  if (!a.video.empty()) {
    std::string ext = fs::path(a.video).extension().string();
    for (auto& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    if (ext != ".avi" && ext != ".mp4")
      throw mopt::Error(a.video + ": --video must end in .avi (MJPG) or .mp4 (mp4v)");
  }
  const mopt::TrackerKind tracker = mopt::parse_tracker_kind(a.tracker);

  mopt::PipelineOptions po;
  po.num_threads = a.threads;
  po.spin_us = mopt::cli::global_options().spin_us;
  po.tracker = tracker;
  po.preset = a.preset;
  po.overrides = a.params;
  po.size_policy = size_policy;
  mopt::Pipeline pipeline(model, po);

  // A folder of sequences (sub-folders of images or Virtual KITTI 2 scenes): each one its own
  // sequence for the tracker, written to OUT/<sequence>/.
  const auto sequences = mopt::io::list_sequences(a.input, a.camera);
  if (sequences.empty()) {
    auto source = mopt::io::open_source(a.input, a.camera);
    return run_camera(a, *model, pipeline, *source, dirs);
  }
  if (!a.video.empty())
    throw mopt::Error("--video writes one sequence, and " + a.input + " holds " +
                      std::to_string(sequences.size()) +
                      " (sequence folders): run each sequence on its own for a video");
  std::fprintf(stderr, "mopt run: %s holds %zu sequences; each is written to %s/<sequence>/\n",
               a.input.c_str(), sequences.size(), a.output.c_str());
  for (const auto& seq : sequences) {
    RunArgs sub = a;
    sub.input = seq.path;
    sub.output = (fs::path(a.output) / seq.name).string();
    dirs.make(sub.output);
    pipeline.reset();
    auto source = mopt::io::open_source(seq.path, a.camera);
    const int rc = run_camera(sub, *model, pipeline, *source, dirs);
    if (rc != 0) return rc;
  }
  return 0;
}

// One camera sequence: `source`'s frames through `pipeline`, outputs under a.output.
int run_camera(const RunArgs& a, const mopt::Model& model, mopt::Pipeline& pipeline,
               mopt::io::FrameSource& source_ref, OutputDirs& dirs) {
  const mopt::SizePolicy size_policy = mopt::parse_size_policy(a.resize);
  const OverlayFormat ov = overlay_format(a.overlay_format);
  int video_fourcc = 0;
  if (!a.video.empty()) {
    std::string ext = fs::path(a.video).extension().string();
    for (auto& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    video_fourcc = ext == ".avi" ? cv::VideoWriter::fourcc('M', 'J', 'P', 'G')
                                 : cv::VideoWriter::fourcc('m', 'p', '4', 'v');
  }
  const bool write_mopt = a.format != "kitti-mots", write_kitti = a.format != "mopt";
  // Output folders first: a folder that cannot be written is an error before any work.
  const fs::path out(a.output);
  if (!a.no_overlay) dirs.make((out / "overlay").string());
  if (!a.no_segments) dirs.make((out / "segments").string());
  if (write_kitti) dirs.make((out / "kitti-mots").string());
  if (!a.video.empty()) {
    const fs::path vdir = fs::path(a.video).parent_path();
    dirs.make(vdir.empty() ? "." : vdir.string());
  }

  mopt::io::FrameSource* source = &source_ref;
  const mopt::io::SourceKind kind = source->kind();
  const mopt::ModelInfo& info = model.info();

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
  if (write_kitti) dirs.make((out / "kitti-mots" / seq_file).string());

  const double video_fps = source->fps() > 0 ? source->fps() : 10;
  RunWriter writer;
  if (write_kitti) writer.set_txt((out / "kitti-mots" / (seq_file + ".txt")).string());
  if (video_fourcc) writer.set_video(a.video, video_fourcc, video_fps);

  // --overwrite: the previous run's files of the kinds this run writes, nothing else (docs/run.md).
  if (a.overwrite) {
    int64_t removed = 0;
    if (write_mopt) removed += PreviousOutputs::remove_label_pngs(out.string());
    if (!a.no_overlay)
      removed += PreviousOutputs::remove((out / "overlay").string(), {".png", ".jpg", ".jpeg"});
    if (!a.no_segments) removed += PreviousOutputs::remove((out / "segments").string(), {".json"});
    if (write_kitti) {
      const fs::path k = out / "kitti-mots";
      removed += PreviousOutputs::remove(k.string(), {".txt"});
      std::error_code ec;
      for (const auto& e : fs::directory_iterator(k, ec))
        if (e.is_directory(ec) && !e.is_symlink(ec))
          removed += PreviousOutputs::remove(e.path().string(), {".png"});
    }
    std::error_code ec;
    if (video_fourcc && fs::is_regular_file(fs::symlink_status(a.video, ec))) {
      if (!fs::remove(a.video, ec) && ec)
        throw mopt::Error(a.video + ": cannot remove the previous run's video: " + ec.message());
      ++removed;
    }
    if (removed > 0)
      std::fprintf(stderr, "mopt run: --overwrite: removed %lld files of a previous run\n",
                   static_cast<long long>(removed));
  }

  const int64_t total = a.max_frames >= 0 && (source->size() < 0 || a.max_frames < source->size())
                            ? a.max_frames
                            : source->size();
  std::fprintf(stderr, "mopt run: %s, %s %s (%s frames), %s, output %s\n", a.model.c_str(),
               mopt::io::source_kind_name(kind), a.input.c_str(),
               total >= 0 ? std::to_string(total).c_str() : "?", tracker_text(a).c_str(),
               a.output.c_str());
  const std::string video_stem = source->sequence();
  Progress progress(a.progress, total);
  int64_t done = 0, skipped = 0;
  int stopped_by = 0;
  double sum_pre = 0, sum_net = 0, sum_post = 0, sum_write = 0;
  bool warned_size = false;
  const auto t_start = Clock::now();
  mopt::io::SourceFrame sf;
  try {
    for (;;) {
      // A signal stops the run between frames: the frame in progress is always completed.
      if ((stopped_by = StopSignals::pending()) != 0) break;
      if (a.max_frames >= 0 && done + skipped >= a.max_frames) break;
      if (!source->next(sf)) break;
      if (!sf.error.empty()) {
        if (a.on_error == "stop")
          throw mopt::Error(sf.error + " (use --on-error skip to skip such frames)");
        progress.message("mopt run: warning: " + sf.error + "; skipped");
        ++skipped;
        continue;
      }
      if (!warned_size && (sf.bgr.rows != pipeline.height() || sf.bgr.cols != pipeline.width())) {
        if (size_policy == mopt::SizePolicy::Error)
          throw mopt::Error(sf.name + ": " + std::to_string(sf.bgr.cols) + "x" +
                            std::to_string(sf.bgr.rows) + " is not the model's input size " +
                            std::to_string(pipeline.width()) + "x" +
                            std::to_string(pipeline.height()) + " (--resize error)");
        const char* how =
            size_policy == mopt::SizePolicy::Letterbox
                ? "scaled to fit, keeping their aspect, and padded (--resize letterbox)"
            : size_policy == mopt::SizePolicy::Crop
                ? "scaled to cover it, keeping their aspect, and cut to it (--resize crop)"
                : "stretched to it (--resize stretch)";
        progress.message("mopt run: note: " + sf.name + " is " + std::to_string(sf.bgr.cols) + "x" +
                         std::to_string(sf.bgr.rows) + ", not the model's " +
                         std::to_string(pipeline.width()) + "x" +
                         std::to_string(pipeline.height()) + ": frames of another size are " + how +
                         ", and the outputs mapped back to the frame's size");
        warned_size = true;
      }
      // Unrelated photos: each one its own sequence (new tracks; ids keep counting up).
      if (a.sequence_per_image && done > 0) pipeline.reset();
      const mopt::PanopticFrame frame = pipeline.step(sf.bgr);
      const mopt::StepTimings& t = pipeline.last_timings();
      sum_pre += t.preprocess_ms;
      sum_net += t.network_ms;
      sum_post += t.postops_ms;

      const auto tw = Clock::now();
      const bool is_video = kind == mopt::io::SourceKind::Video;
      const std::string stem = mopt::tools::output_stem(
          kind == mopt::io::SourceKind::Vkitti2Scene, is_video,
          is_video ? video_stem : fs::path(sf.name).stem().string(), sf.number);
      // All of a frame's files, its txt lines and its video image, or none of them.
      writer.begin_frame();
      if (write_mopt)
        writer.write_image((out / (stem + ".png")).string(),
                           mopt::io::encode_mopt_label(frame, sf.name));
      if (write_kitti) {
        writer.write_image((out / "kitti-mots" / seq_file / (stem + ".png")).string(),
                           mopt::io::encode_kitti_mots_png(frame, kitti_class, sf.name));
        cv::Mat mask;
        std::string lines;
        for (const auto& s : frame.segments) {
          if (!s.is_thing || s.track_id <= 0 || s.area <= 0) continue;
          if (s.class_id < 0 || s.class_id >= static_cast<int>(kitti_class.size())) continue;
          cv::compare(frame.track_map, cv::Scalar(s.track_id), mask, cv::CMP_EQ);
          lines += std::to_string(sf.number) + " " +
                   std::to_string(kitti_class[s.class_id] * 1000 + s.track_id) + " " +
                   std::to_string(kitti_class[s.class_id]) + " " +
                   std::to_string(frame.class_map.rows) + " " +
                   std::to_string(frame.class_map.cols) + " " + mopt::eval::rle_encode(mask) + "\n";
        }
        writer.add_txt(lines);
      }
      if (!a.no_segments) {
        mopt::io::SegmentsInfo si{sf.number, sf.name, names};
        writer.write((out / "segments" / (stem + ".json")).string(),
                     mopt::io::segments_json(frame, si));
      }
      if (!a.no_overlay || video_fourcc) {
        const cv::Mat overlay = mopt::io::render_overlay(sf.bgr, frame, colours, 0.5, names);
        if (!a.no_overlay)
          writer.write_image((out / "overlay" / (stem + ov.ext)).string(), overlay, ov.params);
        if (video_fourcc) writer.add_video_frame(overlay);
      }
      writer.end_frame();
      sum_write += std::chrono::duration<double, std::milli>(Clock::now() - tw).count();
      ++done;
      progress.update(done + skipped, false);
    }
    if (stopped_by == 0) stopped_by = StopSignals::pending();
    progress.update(done + skipped, true);
    if (done == 0 && stopped_by == 0) throw mopt::Error(a.input + ": no frame could be processed");
    writer.finish();
  } catch (...) {
    // Frames already written stay whole: their files, their txt lines and, when it is still
    // good, the video of them.
    writer.finish_after_error();
    throw;
  }
  const double total_s = std::chrono::duration<double>(Clock::now() - t_start).count();
  const double n = static_cast<double>(std::max<int64_t>(done, 1));
  std::printf("mopt run: %lld frames (%lld skipped) in %.2f s, %.2f fps%s\n",
              static_cast<long long>(done), static_cast<long long>(skipped), total_s,
              static_cast<double>(done) / total_s, stopped_by ? ", interrupted" : "");
  if (done > 0)
    std::printf(
        "  mean per frame: network %.2f ms, post-ops %.2f ms, preprocess %.2f ms, writing %.2f "
        "ms\n",
        sum_net / n, sum_post / n, sum_pre / n, sum_write / n);
  std::fflush(stdout);
  if (stopped_by != 0) {
    std::fprintf(stderr,
                 "mopt run: interrupted by %s after %lld frames; their files, the KITTI-MOTS txt "
                 "and the video are complete\n",
                 StopSignals::name(stopped_by), static_cast<long long>(done));
    return 128 + stopped_by;
  }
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
  cmd->add_option("--output,-o", a->output,
                  "output folder (created if missing; a non-empty one needs --overwrite)")
      ->required();
  cmd->add_option("--format", a->format,
                  "labels: mopt (16-bit PNG, class*1000+track, 65535 void), kitti-mots (PNG + "
                  "txt in OUT/kitti-mots/), or all; LiDAR graphs write SemanticKITTI .label files "
                  "(OUT/sequences/NN/predictions/)")
      ->capture_default_str();
  cmd->add_option("--video", a->video, "also write the overlays as a video (.avi MJPG, .mp4 mp4v)");
  cmd->add_option("--tracker", a->tracker, "embedding or mask-iou")->capture_default_str();
  cmd->add_option("--preset", a->preset,
                  "post-op preset: paper (the MOPT paper's settings as written: u_s, u_p 0.5, u_a "
                  "375 camera / 32 LiDAR, N_T 3 = frames t-1..t-3, ids attached before fusion, "
                  "embeddings only; docs/postops.md); --param overrides it");
  cmd->add_option("--param", a->params,
                  "post-op override key=value (u_s, u_p, u_a, n_t, distance_gate, overlap_thr, "
                  "mask_logit_scale, min_iou, box_iou_weight, window_exact, "
                  "associate_before_fusion); repeatable");
  cmd->add_option("--threads", a->threads, "kernel threads (default: all cores)");
  cmd->add_option("--on-error", a->on_error, "an unreadable frame: stop or skip")
      ->capture_default_str();
  cmd->add_option("--resize", a->resize,
                  "a frame not of the model's size: letterbox (scale to fit, keep the aspect, pad; "
                  "the default), crop (scale to cover, keep the aspect, cut the centre), stretch, "
                  "or error; the outputs are always at the frame's size")
      ->capture_default_str();
  cmd->add_option("--camera", a->camera, "Virtual KITTI 2 camera (default 0)");
  cmd->add_option("--max-frames", a->max_frames, "stop after this many frames");
  cmd->add_option("--progress", a->progress, "auto, bar, lines or none")->capture_default_str();
  cmd->add_option("--overlay-format", a->overlay_format,
                  "overlays: jpg (quality 90) or png; auto: jpg for camera frames, png for LiDAR "
                  "range overlays and bird's-eye views")
      ->capture_default_str();
  cmd->add_flag("--overwrite", a->overwrite,
                "write into a non-empty output folder, first removing the previous run's files of "
                "the kinds this run writes (docs/run.md)");
  cmd->add_flag("--no-overlay", a->no_overlay,
                "do not write overlays (LiDAR: nor bird's-eye views)");
  cmd->add_flag("--no-segments", a->no_segments, "do not write segment JSON files");
  cmd->add_flag("--sequence-per-image", a->sequence_per_image,
                "each frame is its own sequence: the tracker starts again on every image (a "
                "folder of unrelated photos); track ids still count up, so they stay unique");
  cmd->add_flag("--reference-kernels", a->reference, "use the reference kernels (slow; testing)");
  cmd->add_flag("--no-winograd", a->no_winograd,
                "run the stride-1 3x3 convs directly, not by Winograd F(4x4, 3x3)");
  cmd->add_flag("--no-verify-weights", a->no_verify_weights,
                "skip the weight checksums at load (Buffer.crc32)");
  return [a]() { return run_run(*a); };
}

}  // namespace

MOPT_REGISTER_COMMAND(setup_run);
