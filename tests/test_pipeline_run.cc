// mopt::Pipeline: preprocessing numbers, and the whole step on the committed tiny graph
// (tests/fixtures/tiny/graph.mopt, 60x120 VKITTI2 classes, random weights).
#include <catch2/catch.hpp>
#include <map>
#include <opencv2/imgproc.hpp>

#include "mopt/error.h"
#include "mopt/pipeline.h"
#include "mopt/session.h"
#include "pipeline/preprocess.h"
#include "synth/synth.h"

using namespace mopt;

namespace {

const std::string kTiny = std::string(MOPT_SOURCE_DIR) + "/tests/fixtures/tiny/graph.mopt";

// Synthetic driving frames cropped to the tiny graph's 120x60 (synth is at least 128 wide).
std::vector<cv::Mat> frames(int n) {
  synth::SynthOptions o;
  o.frames = n;
  o.width = 128;
  o.height = 60;
  synth::SynthSequence seq(o, 0);
  std::vector<cv::Mat> out;
  for (int i = 0; i < n; ++i) out.push_back(seq.render(i).rgb(cv::Rect(0, 0, 120, 60)).clone());
  return out;
}

// Every segment's area is its pixel count; thing pixels carry their segment's track id.
void check_consistent(const PanopticFrame& f) {
  std::map<std::pair<int, int>, int64_t> count;  // (class, track) -> pixels
  for (int y = 0; y < f.class_map.rows; ++y)
    for (int x = 0; x < f.class_map.cols; ++x) {
      const int c = f.class_map.at<uint8_t>(y, x);
      if (c != kVoidClass) ++count[{c, f.track_map.at<int32_t>(y, x)}];
    }
  int64_t total = 0;
  for (const auto& s : f.segments) {
    if (s.area == 0) continue;
    CHECK(count[{s.class_id, s.is_thing ? s.track_id : 0}] == s.area);
    if (s.is_thing) CHECK(s.track_id >= 1);
    total += s.area;
  }
  int64_t pixels = 0;
  for (const auto& kv : count) pixels += kv.second;
  CHECK(total == pixels);
}

}  // namespace

TEST_CASE("preprocessing: channel order, (x - mean) / std, zero padding") {
  InputInfo in;
  in.name = "image";
  in.shape = {1, 4, 4, 3};
  in.channel_order = ChannelOrder::RGB;
  in.mean = {10, 20, 30};
  in.std = {2, 4, 5};
  // A 2x3 BGR image: pixel (y, x) = (B, G, R) = (x, 100 + y, 200).
  std::vector<uint8_t> img(2 * 3 * 3);
  for (int y = 0; y < 2; ++y)
    for (int x = 0; x < 3; ++x) {
      img[(y * 3 + x) * 3 + 0] = static_cast<uint8_t>(x);
      img[(y * 3 + x) * 3 + 1] = static_cast<uint8_t>(100 + y);
      img[(y * 3 + x) * 3 + 2] = 200;
    }
  std::vector<float> dst(4 * 4 * 3, 7.0f);
  preprocess_image(img.data(), 2, 3, 0, ChannelOrder::BGR, in, dst.data());
  // Model channel 0 = R: (200 - 10) / 2 = 95; 1 = G: (101 - 20) / 4 = 20.25; 2 = B: (2 - 30) / 5.
  const float* p = &dst[(1 * 4 + 2) * 3];
  CHECK(p[0] == Approx(95.0f));
  CHECK(p[1] == Approx(20.25f));
  CHECK(p[2] == Approx(-5.6f));
  CHECK(dst[0 * 3 + 1] == Approx(20.0f));  // (100 - 20) / 4
  // Padding: column 3 and rows 2..3 are 0, whatever was there.
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 4; ++x)
      if (y >= 2 || x >= 3)
        for (int c = 0; c < 3; ++c) CHECK(dst[(y * 4 + x) * 3 + c] == 0.0f);
  // An RGB source into an RGB model: no swap.
  preprocess_image(img.data(), 2, 3, 0, ChannelOrder::RGB, in, dst.data());
  CHECK(dst[(1 * 4 + 2) * 3 + 0] == Approx(-4.0f));  // (2 - 10) / 2
  // Row stride: a 2x3 view of a 2x5 image.
  std::vector<uint8_t> wide(2 * 5 * 3, 50);
  preprocess_image(wide.data(), 2, 3, 15, ChannelOrder::RGB, in, dst.data());
  CHECK(dst[(1 * 4 + 2) * 3 + 2] == Approx(4.0f));  // (50 - 30) / 5
  CHECK_THROWS_WITH(preprocess_image(img.data(), 5, 3, 0, ChannelOrder::BGR, in, dst.data()),
                    Catch::Contains("does not fit"));
  in.std[1] = 0;
  CHECK_THROWS_WITH(preprocess_image(img.data(), 2, 3, 0, ChannelOrder::BGR, in, dst.data()),
                    Catch::Contains("std[1]"));
}

TEST_CASE("Pipeline steps the tiny graph: consistent frames, timings, stable ownership") {
  auto model = Model::load(kTiny);
  Pipeline p(model);
  CHECK(p.height() == 60);
  CHECK(p.width() == 120);
  CHECK(p.params().fusion.num_stuff == 11);
  CHECK(p.params().fusion.num_thing == 3);
  CHECK(p.params().fusion.min_stuff_area == 6);  // the graph's u_a
  const auto imgs = frames(3);
  const PanopticFrame f0 = p.step(imgs[0]);
  REQUIRE(f0.class_map.size() == cv::Size(120, 60));
  REQUIRE(f0.track_map.size() == cv::Size(120, 60));
  CHECK(p.last_timings().network_ms > 0);
  CHECK(p.last_timings().postops_ms > 0);
  check_consistent(f0);
  int things = 0;
  for (const auto& s : f0.segments) things += s.is_thing && s.area > 0;
  CHECK(things > 0);  // the random tiny graph does detect things on these frames
  const cv::Mat kept = f0.track_map.clone();
  const PanopticFrame f1 = p.step(imgs[1]);
  check_consistent(f1);
  // The frame we still hold was not overwritten by the next step.
  CHECK(cv::countNonZero(kept != f0.track_map) == 0);

  // The raw RGB buffer gives exactly what the BGR Mat gives (a fresh pipeline: same tracker state).
  Pipeline q(model);
  cv::Mat rgb;
  cv::cvtColor(imgs[0], rgb, cv::COLOR_BGR2RGB);
  const PanopticFrame r0 = q.step(rgb.data, 60, 120, ChannelOrder::RGB);
  CHECK(cv::countNonZero(r0.class_map != f0.class_map) == 0);
  CHECK(cv::countNonZero(r0.track_map != f0.track_map) == 0);
  REQUIRE(r0.segments.size() == f0.segments.size());
  for (size_t i = 0; i < r0.segments.size(); ++i) {
    CHECK(r0.segments[i].track_id == f0.segments[i].track_id);
    CHECK(r0.segments[i].score == f0.segments[i].score);
  }
}

TEST_CASE("Pipeline: reset starts a new sequence without reusing ids") {
  auto model = Model::load(kTiny);
  Pipeline p(model);
  const auto imgs = frames(1);
  const PanopticFrame a = p.step(imgs[0]);
  int max_id = 0;
  for (const auto& s : a.segments) max_id = std::max(max_id, s.track_id);
  REQUIRE(max_id > 0);
  p.reset();
  const PanopticFrame b = p.step(imgs[0]);
  for (const auto& s : b.segments)
    if (s.is_thing && s.area > 0) CHECK(s.track_id > max_id);
}

TEST_CASE("Pipeline: image size policy, bad images, bad options") {
  auto model = Model::load(kTiny);
  const auto imgs = frames(1);
  cv::Mat big;
  cv::resize(imgs[0], big, cv::Size(240, 120), 0, 0, cv::INTER_NEAREST);
  Pipeline strict(model);
  CHECK_THROWS_WITH(strict.step(big),
                    Catch::Contains("240x120") && Catch::Contains("model's input size 120x60"));
  CHECK_THROWS_WITH(strict.step(cv::Mat()), Catch::Contains("empty image"));
  CHECK_THROWS_WITH(strict.step(cv::Mat(60, 120, CV_32FC3)), Catch::Contains("8-bit"));

  PipelineOptions o;
  o.size_policy = SizePolicy::Stretch;
  Pipeline loose(model, o);
  const PanopticFrame f = loose.step(big);
  REQUIRE(f.class_map.size() == cv::Size(240, 120));
  check_consistent(f);
  // Scaling back is nearest neighbour: each 2x2 block is one label.
  for (int y = 0; y < 120; y += 2)
    for (int x = 0; x < 240; x += 2)
      REQUIRE(f.class_map.at<uint8_t>(y + 1, x + 1) == f.class_map.at<uint8_t>(y, x));

  PipelineOptions bad;
  bad.overrides = {"no_such_param=1"};
  CHECK_THROWS_AS(Pipeline(model, bad), Error);
  PipelineOptions u;
  u.overrides = {"u_a=100", "n_t=5"};
  Pipeline overridden(model, u);
  CHECK(overridden.params().fusion.min_stuff_area == 100);
  CHECK(overridden.params().tracker.window == 5);
  CHECK(parse_tracker_kind("mask-iou") == TrackerKind::MaskIou);
  CHECK_THROWS_WITH(parse_tracker_kind("kalman"), Catch::Contains("kalman"));
  PipelineOptions m;
  m.tracker = TrackerKind::MaskIou;
  Pipeline iou(model, m);
  check_consistent(iou.step(imgs[0]));
}

TEST_CASE("Pipeline: letterbox and crop keep a 4:3 image's aspect and map the result back") {
  auto model = Model::load(kTiny);  // 120x60 (2:1)
  const auto imgs = frames(1);
  cv::Mat img43;
  cv::resize(imgs[0], img43, cv::Size(96, 72), 0, 0, cv::INTER_LINEAR);  // 4:3
  const int C = 3;

  // Letterbox: scale min(120/96, 60/72) = 5/6 -> 80x60 at the left; columns 80..119 are padding
  // (exactly 0 after normalisation), the result is 96x72.
  PipelineOptions lo;
  lo.size_policy = SizePolicy::Letterbox;
  Pipeline lb(model, lo);
  const PanopticFrame f = lb.step(img43);
  REQUIRE(f.class_map.size() == cv::Size(96, 72));
  check_consistent(f);
  const TensorView in = lb.session().input("image");
  const int64_t W = in.shape[2];
  const float* x = static_cast<const float*>(in.data);
  double inside = 0, padding = 0;
  for (int y = 0; y < 60; ++y)
    for (int c = 0; c < W; ++c)
      for (int k = 0; k < C; ++k) {
        const double v = std::abs(x[(y * W + c) * C + k]);
        (c < 80 ? inside : padding) += v;
      }
  CHECK(padding == 0.0);
  CHECK(inside > 0.0);
  for (const auto& s : f.segments) {
    CHECK(s.area > 0);
    CHECK(s.box.x >= 0);
    CHECK(s.box.br().x <= 96.0f + 1e-3f);
  }

  // Crop: scale max(120/96, 60/72) = 5/4 -> 120x90, the centre 120x60 (rows 15..74) is the input;
  // image rows 0..11 and 60..71 are outside the cut: void in the result.
  PipelineOptions co;
  co.size_policy = SizePolicy::Crop;
  Pipeline cr(model, co);
  const PanopticFrame g = cr.step(img43);
  REQUIRE(g.class_map.size() == cv::Size(96, 72));
  check_consistent(g);
  for (int y : {0, 11, 60, 71}) CHECK(cv::countNonZero(g.class_map.row(y) != kVoidClass) == 0);
  CHECK(cv::countNonZero(g.class_map.rowRange(12, 60) != kVoidClass) > 0);

  CHECK(parse_size_policy("letterbox") == SizePolicy::Letterbox);
  CHECK(parse_size_policy("stretch") == SizePolicy::Stretch);
  CHECK_THROWS_WITH(parse_size_policy("fit"), Catch::Contains("letterbox, crop, stretch or error"));
}

TEST_CASE("Pipeline: the paper preset sets the paper's post-ops, --param still overrides it") {
  auto model = Model::load(kTiny);
  PipelineOptions o;
  o.preset = "paper";
  Pipeline paper(model, o);
  CHECK(paper.params().tracker.window == 3);
  CHECK(paper.params().tracker.window_exact);
  CHECK(paper.params().tracker.associate_before_fusion);
  CHECK(paper.params().tracker.box_iou_weight == 0);
  CHECK(paper.params().fusion.min_stuff_area == 375);
  check_consistent(paper.step(frames(1)[0]));
  o.overrides = {"n_t=5"};
  CHECK(Pipeline(model, o).params().tracker.window == 5);
  o.tracker = TrackerKind::MaskIou;
  CHECK_THROWS_WITH(Pipeline(model, o), Catch::Contains("no mask-iou tracker"));
  PipelineOptions unknown;
  unknown.preset = "efficientps";
  CHECK_THROWS_WITH(Pipeline(model, unknown), Catch::Contains("unknown post-op preset"));
}
