#include "run_lidar.h"

#include <array>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "command.h"
#include "io/lidar_render.h"
#include "io/scan_source.h"
#include "io/semantickitti.h"
#include "io/writers.h"
#include "mopt/error.h"
#include "mopt/pipeline.h"
#include "progress.h"
#include "run_outputs.h"

namespace fs = std::filesystem;

namespace mopt::tools {

namespace {

using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

std::string scan_stem(int64_t number) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%06lld", static_cast<long long>(number));
  return buf;
}

}  // namespace

int run_lidar(const RunArgs& a, std::shared_ptr<const Model> model, OutputDirs& dirs) {
  if (a.format != "mopt" && a.format != "semantickitti")
    throw Error("--format " + a.format +
                ": LiDAR output is SemanticKITTI .label (--format "
                "semantickitti, the default for LiDAR graphs)");
  if (a.on_error != "stop" && a.on_error != "skip")
    throw Error("--on-error must be stop or skip, not '" + a.on_error + "'");
  // Range overlays and bird's-eye views are flat colours and single-pixel points, which JPEG
  // blurs: PNG unless asked otherwise.
  std::string overlay_ext = ".png";
  std::vector<int> overlay_params;
  if (a.overlay_format == "jpg" || a.overlay_format == "jpeg") {
    overlay_ext = ".jpg";
    overlay_params = {cv::IMWRITE_JPEG_QUALITY, 90};
  } else if (a.overlay_format != "auto" && a.overlay_format != "png") {
    throw Error("--overlay-format must be jpg or png, not '" + a.overlay_format + "'");
  }
  int video_fourcc = 0;
  if (!a.video.empty()) {
    const std::string ext = fs::path(a.video).extension().string();
    if (ext == ".avi")
      video_fourcc = cv::VideoWriter::fourcc('M', 'J', 'P', 'G');
    else if (ext == ".mp4")
      video_fourcc = cv::VideoWriter::fourcc('m', 'p', '4', 'v');
    else
      throw Error(a.video + ": --video must end in .avi (MJPG) or .mp4 (mp4v)");
    const fs::path vdir = fs::path(a.video).parent_path();
    dirs.make(vdir.empty() ? "." : vdir.string());
  }
  const ModelInfo& info = model->info();
  std::vector<std::string> names;
  std::vector<std::array<uint8_t, 3>> colours;
  for (const auto& c : info.classes) {
    names.push_back(c.name);
    colours.push_back({c.r, c.g, c.b});
  }
  const std::vector<uint16_t> raw_ids = io::semantickitti_raw_ids(names);
  const std::vector<io::ScanSequence> sequences = io::list_scan_sequences(a.input);

  PipelineOptions po;
  po.num_threads = a.threads;
  po.spin_us = mopt::cli::global_options().spin_us;
  po.tracker = parse_tracker_kind(a.tracker);
  po.preset = a.preset;
  po.overrides = a.params;
  Pipeline pipeline(model, po);

  int64_t total = 0;
  for (const auto& s : sequences) total += static_cast<int64_t>(s.scans.size());
  if (a.max_frames >= 0) total = std::min(total, a.max_frames);
  // Output folders before any work.
  const fs::path out(a.output);
  for (const auto& s : sequences) {
    const fs::path dir = out / "sequences" / s.name;
    dirs.make((dir / "predictions").string());
    if (!a.no_overlay) {
      dirs.make((dir / "overlay").string());
      dirs.make((dir / "bev").string());
    }
    if (!a.no_segments) dirs.make((dir / "segments").string());
  }
  RunWriter writer;
  if (video_fourcc) writer.set_video(a.video, video_fourcc, 10.0);
  // --overwrite: the previous run's files of the kinds this run writes, in every sequence folder.
  if (a.overwrite) {
    int64_t removed = 0;
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(out / "sequences", ec)) {
      if (!e.is_directory(ec) || e.is_symlink(ec)) continue;
      removed += PreviousOutputs::remove((e.path() / "predictions").string(), {".label"});
      if (!a.no_overlay) {
        removed += PreviousOutputs::remove((e.path() / "overlay").string(), {".png", ".jpg"});
        removed += PreviousOutputs::remove((e.path() / "bev").string(), {".png", ".jpg"});
      }
      if (!a.no_segments)
        removed += PreviousOutputs::remove((e.path() / "segments").string(), {".json"});
    }
    if (video_fourcc && fs::is_regular_file(fs::symlink_status(a.video, ec))) {
      if (!fs::remove(a.video, ec) && ec)
        throw Error(a.video + ": cannot remove the previous run's video: " + ec.message());
      ++removed;
    }
    if (removed > 0)
      std::fprintf(stderr, "mopt run: --overwrite: removed %lld files of a previous run\n",
                   static_cast<long long>(removed));
  }
  std::fprintf(stderr, "mopt run: %s, %zu LiDAR sequence(s) in %s (%lld scans), %s, output %s\n",
               a.model.c_str(), sequences.size(), a.input.c_str(), static_cast<long long>(total),
               tracker_text(a).c_str(), a.output.c_str());

  Progress progress(a.progress, total, "scans");
  int64_t done = 0, skipped = 0, points_sum = 0;
  int stopped_by = 0;
  double sum_pre = 0, sum_net = 0, sum_post = 0, sum_knn = 0, sum_write = 0;
  const auto t_start = Clock::now();
  std::vector<float> points;
  try {
    for (const auto& seq : sequences) {
      pipeline.reset();  // each sequence is its own for the tracker
      const fs::path dir = out / "sequences" / seq.name;
      for (const auto& scan : seq.scans) {
        // A signal stops the run between scans: the scan in progress is always completed.
        if ((stopped_by = StopSignals::pending()) != 0) break;
        if (a.max_frames >= 0 && done + skipped >= a.max_frames) break;
        std::string error = scan.error.empty() ? io::read_scan(scan.path, points) : scan.error;
        if (!error.empty()) {
          if (a.on_error == "stop")
            throw Error(error + " (use --on-error skip to skip such scans)");
          progress.message("mopt run: warning: " + error + "; skipped");
          ++skipped;
          continue;
        }
        const size_t n = points.size() / 4;
        const LidarFrame frame = pipeline.step(PointCloud(points.data(), n, 4));
        const StepTimings& t = pipeline.last_timings();
        sum_pre += t.preprocess_ms;
        sum_net += t.network_ms;
        sum_post += t.postops_ms;
        sum_knn += t.backproject_ms;
        points_sum += static_cast<int64_t>(n);

        const auto tw = Clock::now();
        // SemanticKITTI names its scans and labels by number: the layout stays.
        const std::string stem = scan_stem(scan.number);
        // All of a scan's files and its video image, or none of them.
        writer.begin_frame();
        writer.write((dir / "predictions" / (stem + ".label")).string(),
                     io::encode_semantickitti_label(frame.point_class, frame.point_track, raw_ids,
                                                    scan.path));
        if (!a.no_segments) {
          io::SegmentsInfo si{scan.number, scan.path, names};
          writer.write((dir / "segments" / (stem + ".json")).string(),
                       io::segments_json(frame.range_frame, si));
        }
        if (!a.no_overlay)
          writer.write_image((dir / "overlay" / (stem + overlay_ext)).string(),
                             io::render_range_overlay(frame.range, frame.range_frame, colours),
                             overlay_params);
        if (!a.no_overlay || video_fourcc) {
          const cv::Mat bev = io::render_bev(points.data(), static_cast<int64_t>(n), 4,
                                             frame.point_class, frame.point_track, colours, names);
          if (!a.no_overlay)
            writer.write_image((dir / "bev" / (stem + overlay_ext)).string(), bev, overlay_params);
          if (video_fourcc) writer.add_video_frame(bev);
        }
        writer.end_frame();
        sum_write += ms_since(tw);
        ++done;
        progress.update(done + skipped, false);
      }
      if (stopped_by != 0 || (a.max_frames >= 0 && done + skipped >= a.max_frames)) break;
    }
    if (stopped_by == 0) stopped_by = StopSignals::pending();
    progress.update(done + skipped, true);
    if (done == 0 && stopped_by == 0) throw Error(a.input + ": no scan could be processed");
    writer.finish();
  } catch (...) {
    // Scans already written stay whole, and so does the video of them when it is still good.
    writer.finish_after_error();
    throw;
  }
  const double total_s = std::chrono::duration<double>(Clock::now() - t_start).count();
  const double k = static_cast<double>(std::max<int64_t>(done, 1));
  std::printf("mopt run: %lld scans (%lld skipped, %.0f points a scan) in %.2f s, %.2f scans/s%s\n",
              static_cast<long long>(done), static_cast<long long>(skipped), points_sum / k,
              total_s, static_cast<double>(done) / total_s, stopped_by ? ", interrupted" : "");
  if (done > 0)
    std::printf(
        "  mean per scan: projection %.2f ms, network %.2f ms, post-ops %.2f ms, kNN %.2f ms, "
        "writing %.2f ms\n",
        sum_pre / k, sum_net / k, sum_post / k, sum_knn / k, sum_write / k);
  std::fflush(stdout);
  if (stopped_by != 0) {
    std::fprintf(stderr,
                 "mopt run: interrupted by %s after %lld scans; their files and the video are "
                 "complete\n",
                 StopSignals::name(stopped_by), static_cast<long long>(done));
    return 128 + stopped_by;
  }
  return 0;
}

}  // namespace mopt::tools
