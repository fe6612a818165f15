// The one-call API: Session + preprocessing + MOPT fusion + track association.
//
//   auto model = mopt::Model::load("ptn.mopt");
//   mopt::Pipeline pipeline(model);
//   for (const cv::Mat& bgr : frames) {
//     mopt::PanopticFrame f = pipeline.step(bgr);  // class map, track map, segments
//   }
//   pipeline.reset();  // next sequence
//
// A Pipeline runs one frame at a time and is not thread-safe; give each thread its own (they can
// share the Model).
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "mopt/model.h"
#include "mopt/panoptic.h"
#include "mopt/postops.h"
#include "mopt/thread_pool.h"

namespace mopt {

enum class TrackerKind { Embedding, MaskIou };
// "embedding" or "mask-iou"; throws mopt::Error otherwise.
TrackerKind parse_tracker_kind(const std::string& name);
const char* tracker_kind_name(TrackerKind kind);

// What step() does with an image whose size is not the model's (metadata image_h x image_w). The
// returned frame always has the image's size: the segments are mapped back with nearest neighbour,
// areas recounted, boxes moved and scaled (and clipped to the image).
enum class SizePolicy {
  Error,      // throw mopt::Error naming both sizes
  Letterbox,  // scale to fit inside the model's size, keeping the aspect; the rest of the input is
              // zero (the mean colour), on the right and at the bottom as the graph's own padding
  Crop,       // scale to cover the model's size, keeping the aspect, and cut the centre; the
              // image's parts outside the cut are void in the result
  Stretch,    // bilinear resize to the model's size, changing the aspect
};
// "letterbox", "crop", "stretch" or "error"; throws mopt::Error otherwise.
SizePolicy parse_size_policy(const std::string& name);

struct PipelineOptions {
  int num_threads = 0;  // kernel threads; 0 = every core (OMP_NUM_THREADS caps it)
  int spin_us = kDefaultSpinMicroseconds;  // SessionOptions::spin_us
  TrackerKind tracker = TrackerKind::Embedding;
  // A post-op preset (apply_postops_preset): "" (the graph's params) or "paper" (the MOPT paper's
  // settings as written; embedding tracker only). Applied after the graph's params.
  std::string preset;
  // Post-op parameter overrides, "key=value" with the keys of postops_param_info()
  // (mopt/postops.h). Applied after the graph's params and the preset.
  std::vector<std::string> overrides;
  SizePolicy size_policy = SizePolicy::Error;
};

// Wall-clock milliseconds of the last step().
struct StepTimings {
  double preprocess_ms = 0;  // colour conversion, normalisation, padding (and resize); LiDAR:
                             // the range projection
  double network_ms = 0;     // Session::run
  double postops_ms = 0;     // fusion + tracking
  double knn_ms = 0;         // LiDAR: kNN from the range image back to the points
};

// A LiDAR scan: `count` points of `stride` floats, x, y, z (metres, sensor frame: x forward, y
// left, z up) and remission first. Not copied: it must outlive the step() call.
struct PointCloud {
  const float* data = nullptr;
  size_t count = 0;
  size_t stride = 4;  // floats per point, >= 4
  PointCloud() = default;
  PointCloud(const float* points, size_t num_points, size_t floats_per_point = 4)
      : data(points), count(num_points), stride(floats_per_point) {}
  // An N x 4 (or wider) CV_32FC1 Mat, one point per row; throws mopt::Error otherwise.
  explicit PointCloud(const cv::Mat& points);
};

// The result of one scan.
struct LidarFrame {
  std::vector<uint8_t> point_class;  // per point: class id, kVoidClass for void
  std::vector<int32_t> point_track;  // per point: track id of a thing, 0 otherwise
  PanopticFrame range_frame;         // the range image's panoptic frame (H x W of the graph)
  cv::Mat range;                     // CV_32FC1 H x W: range of the closest point, 0 where empty
};

class Session;

class Pipeline {
 public:
  // Throws mopt::Error when the model lacks a standard PanopticTrackNet input/output
  // (graphs/README.md), e.g. the embedding tracker on a graph without `embeddings`.
  explicit Pipeline(std::shared_ptr<const Model> model, const PipelineOptions& options = {});
  ~Pipeline();
  Pipeline(const Pipeline&) = delete;
  Pipeline& operator=(const Pipeline&) = delete;

  // One frame: an 8-bit BGR image (CV_8UC3; CV_8UC1 grey and CV_8UC4 BGRA are converted). Camera
  // graphs only. The returned Mats are the caller's: a later step() never writes into a frame that
  // is still referenced (buffers are reused only once the caller has let go of them).
  PanopticFrame step(const cv::Mat& bgr);
  // The same from a raw 8-bit HWC buffer with 3 channels in `order` (RGB or BGR) and `row_stride`
  // bytes per row (0 = width * 3).
  PanopticFrame step(const uint8_t* data, int height, int width, ChannelOrder order,
                     size_t row_stride = 0);
  // One LiDAR scan (LiDAR graphs only): range projection as the graph's metadata says, the
  // graph, fusion and tracking on the range image, then every point gets the class and track
  // of the range image's segments by kNN (also points hidden behind a closer point of the same
  // pixel and points outside the vertical field of view). Throws mopt::Error for an empty cloud,
  // a stride < 4 or a non-finite coordinate (naming the point).
  LidarFrame step(const PointCloud& cloud);
  // Starts a new sequence: the tracker forgets its tracks. Ids keep counting up, unique over the
  // pipeline's life, unless `restart_ids`: then they start at 1 (unique within the sequence, as
  // SemanticKITTI's 16-bit ids need; mopt::Runner restarts them for every LiDAR sequence).
  void reset(bool restart_ids = false);

  const StepTimings& last_timings() const { return timings_; }
  const Model& model() const { return *model_; }
  const PostopsParams& params() const { return params_; }
  // The model's unpadded input size.
  int height() const { return height_; }
  int width() const { return width_; }
  // The session (e.g. to read a debug output of the last step).
  Session& session() { return *session_; }

 private:
  PanopticFrame run_network_and_postops();
  // Maps a frame of the model's size back to an image of `size`: model pixels `roi` show the
  // image's pixels `area` (the rest of the image is void).
  void map_back(PanopticFrame& frame, cv::Size size, cv::Rect roi, cv::Rect area);

  std::shared_ptr<const Model> model_;
  PipelineOptions options_;
  PostopsParams params_;
  std::unique_ptr<Session> session_;
  std::shared_ptr<ThreadPool> pool_;  // the session's: the host-side loops run on it too
  struct LidarBuffers;                // reused from scan to scan
  std::unique_ptr<LidarBuffers> lidar_;
  std::unique_ptr<Fusion> fusion_;
  std::unique_ptr<Tracker> tracker_;
  FusionResult result_;
  cv::Mat converted_;  // reused for grey/BGRA conversion and resizing
  cv::Mat resized_segments_;
  const InputInfo* input_ = nullptr;
  int height_ = 0, width_ = 0;
  StepTimings timings_;
};

}  // namespace mopt
