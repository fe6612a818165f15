#include "run_lidar.h"

#include <array>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <opencv2/videoio.hpp>

#include "io/lidar_render.h"
#include "io/scan_source.h"
#include "io/semantickitti.h"
#include "io/writers.h"
#include "mopt/error.h"
#include "mopt/pipeline.h"
#include "progress.h"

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

int run_lidar(const RunArgs& a, std::shared_ptr<const Model> model) {
  if (a.format != "mopt" && a.format != "semantickitti")
    throw Error("--format " + a.format +
                ": LiDAR output is SemanticKITTI .label (--format "
                "semantickitti, the default for LiDAR graphs)");
  if (a.on_error != "stop" && a.on_error != "skip")
    throw Error("--on-error must be stop or skip, not '" + a.on_error + "'");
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
    io::check_writable_dir(vdir.empty() ? "." : vdir.string());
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
  po.tracker = parse_tracker_kind(a.tracker);
  po.overrides = a.params;
  Pipeline pipeline(model, po);

  int64_t total = 0;
  for (const auto& s : sequences) total += static_cast<int64_t>(s.scans.size());
  if (a.max_frames >= 0) total = std::min(total, a.max_frames);
  // Output folders before any work.
  const fs::path out(a.output);
  for (const auto& s : sequences) {
    const fs::path dir = out / "sequences" / s.name;
    io::check_writable_dir((dir / "predictions").string());
    if (!a.no_overlay) {
      io::check_writable_dir((dir / "overlay").string());
      io::check_writable_dir((dir / "bev").string());
    }
    if (!a.no_segments) io::check_writable_dir((dir / "segments").string());
  }
  std::fprintf(stderr,
               "mopt run: %s, %zu LiDAR sequence(s) in %s (%lld scans), %s tracker, output %s\n",
               a.model.c_str(), sequences.size(), a.input.c_str(), static_cast<long long>(total),
               a.tracker.c_str(), a.output.c_str());

  Progress progress(a.progress, total, "scans");
  cv::VideoWriter video;
  std::string video_tmp;
  int64_t done = 0, skipped = 0, points_sum = 0;
  double sum_pre = 0, sum_net = 0, sum_post = 0, sum_knn = 0, sum_write = 0;
  const auto t_start = Clock::now();
  std::vector<float> points;
  for (const auto& seq : sequences) {
    pipeline.reset();  // each sequence is its own for the tracker
    const fs::path dir = out / "sequences" / seq.name;
    for (const auto& scan : seq.scans) {
      if (a.max_frames >= 0 && done + skipped >= a.max_frames) break;
      std::string error = scan.error.empty() ? io::read_scan(scan.path, points) : scan.error;
      if (!error.empty()) {
        if (a.on_error == "stop") throw Error(error + " (use --on-error skip to skip such scans)");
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
      const std::string stem = scan_stem(scan.number);
      io::write_file_atomic(
          (dir / "predictions" / (stem + ".label")).string(),
          io::encode_semantickitti_label(frame.point_class, frame.point_track, raw_ids, scan.path));
      if (!a.no_segments) {
        io::SegmentsInfo si{scan.number, scan.path, names};
        io::write_file_atomic((dir / "segments" / (stem + ".json")).string(),
                              io::segments_json(frame.range_frame, si));
      }
      if (!a.no_overlay)
        io::write_image_atomic((dir / "overlay" / (stem + ".png")).string(),
                               io::render_range_overlay(frame.range, frame.range_frame, colours));
      if (!a.no_overlay || video_fourcc) {
        const cv::Mat bev = io::render_bev(points.data(), static_cast<int64_t>(n), 4,
                                           frame.point_class, frame.point_track, colours, names);
        if (!a.no_overlay) io::write_image_atomic((dir / "bev" / (stem + ".png")).string(), bev);
        if (video_fourcc) {
          if (!video.isOpened()) {
            const fs::path vp(a.video);
            video_tmp = (vp.parent_path() / (vp.stem().string() + ".tmp" + vp.extension().string()))
                            .string();
            if (!video.open(video_tmp, video_fourcc, 10.0, bev.size()))
              throw Error(a.video + ": OpenCV cannot write this video; try an .avi file");
          }
          video.write(bev);
        }
      }
      sum_write += ms_since(tw);
      ++done;
      progress.update(done + skipped, false);
    }
  }
  progress.update(done + skipped, true);
  if (video.isOpened()) {
    video.release();
    std::error_code ec;
    fs::rename(video_tmp, a.video, ec);
    if (ec) throw Error(a.video + ": cannot rename " + video_tmp + ": " + ec.message());
  }
  if (done == 0) throw Error(a.input + ": no scan could be processed");
  const double total_s = std::chrono::duration<double>(Clock::now() - t_start).count();
  const double k = static_cast<double>(done);
  std::printf(
      "mopt run: %lld scans (%lld skipped, %.0f points a scan) in %.2f s, %.2f scans/s\n"
      "  mean per scan: projection %.2f ms, network %.2f ms, post-ops %.2f ms, kNN %.2f ms, "
      "writing %.2f ms\n",
      static_cast<long long>(done), static_cast<long long>(skipped), points_sum / k, total_s,
      k / total_s, sum_pre / k, sum_net / k, sum_post / k, sum_knn / k, sum_write / k);
  return 0;
}

}  // namespace mopt::tools
