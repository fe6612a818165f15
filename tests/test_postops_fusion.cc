// MOPT fusion: parity with exporter/mopt_export/fusion_ref.py on recorded cases, hand-computed
// cases and the degenerate cases of docs/postops.md.
#include <catch2/catch.hpp>
#include <cstring>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include "mopt/error.h"
#include "mopt/postops.h"

namespace {

using mopt::Detections;
using mopt::Fusion;
using mopt::FusionParams;
using mopt::FusionResult;
using mopt::SemanticLogits;

// A small frame: semantic logits H x W x C (all `fill`), plus detections built with add().
struct Scene {
  int H, W, C;
  std::vector<float> sem;
  std::vector<float> boxes, scores, masks;
  std::vector<int32_t> classes;
  Scene(int h, int w, int c, float fill = 0.0f) : H(h), W(w), C(c), sem(size_t(h) * w * c, fill) {}
  float& logit(int i, int j, int c) { return sem[(size_t(i) * W + j) * C + c]; }
  void add(float x1, float y1, float x2, float y2, float score, int label, float mask_value) {
    boxes.insert(boxes.end(), {x1, y1, x2, y2});
    scores.push_back(score);
    classes.push_back(label);
    masks.insert(masks.end(), mopt::kMaskSize * mopt::kMaskSize, mask_value);
  }
  SemanticLogits logits() const { return {sem.data(), H, W, C}; }
  Detections dets() const {
    Detections d;
    d.count = static_cast<int>(scores.size());
    d.boxes = boxes.data();
    d.scores = scores.data();
    d.classes = classes.data();
    d.mask_logits = masks.data();
    return d;
  }
};

FusionParams small_params(int num_stuff, int num_thing, int min_area) {
  FusionParams p;
  p.num_stuff = num_stuff;
  p.num_thing = num_thing;
  p.min_stuff_area = min_area;
  return p;
}

int count(const cv::Mat& m, int value) {
  int n = 0;
  for (int i = 0; i < m.rows; ++i)
    for (int j = 0; j < m.cols; ++j)
      n += (m.type() == CV_8UC1 ? m.at<uint8_t>(i, j) : m.at<int32_t>(i, j)) == value;
  return n;
}

template <typename T>
void read_into(std::ifstream& f, std::vector<T>& v, size_t n) {
  v.resize(n);
  f.read(reinterpret_cast<char*>(v.data()), std::streamsize(n * sizeof(T)));
}

}  // namespace

TEST_CASE("fusion matches the Python reference on recorded cases") {
  for (int n = 0; n < 4; ++n) {
    const std::string path = std::string(MOPT_SOURCE_DIR) + "/tests/fixtures/postops/fusion_case" +
                             std::to_string(n) + ".bin";
    INFO(path);
    std::ifstream f(path, std::ios::binary);
    REQUIRE(f.good());
    char magic[8];
    f.read(magic, 8);
    REQUIRE(std::string(magic, 8) == "MOPTPF01");
    int32_t hdr[9];
    float fp[3];
    f.read(reinterpret_cast<char*>(hdr), sizeof(hdr));
    f.read(reinterpret_cast<char*>(fp), sizeof(fp));
    const int hp = hdr[0], wp = hdr[1], C = hdr[2], H = hdr[3], W = hdr[4], D = hdr[5];
    FusionParams p = small_params(hdr[6], hdr[7], hdr[8]);
    p.u_p = fp[0];
    p.overlap_thr = fp[1];
    p.mask_logit_scale = fp[2];
    std::vector<int8_t> sem_q, mask_q;
    std::vector<float> boxes, scores;
    std::vector<int32_t> classes, det_map;
    std::vector<uint8_t> class_map;
    read_into(f, sem_q, size_t(hp) * wp * C);
    read_into(f, boxes, size_t(D) * 4);
    read_into(f, scores, D);
    read_into(f, classes, D);
    read_into(f, mask_q, size_t(D) * 28 * 28);
    read_into(f, class_map, size_t(H) * W);
    read_into(f, det_map, size_t(H) * W);
    REQUIRE(f.good());
    std::vector<float> sem(sem_q.size()), masks(mask_q.size());
    for (size_t k = 0; k < sem.size(); ++k) sem[k] = float(sem_q[k]) / 16.0f;
    for (size_t k = 0; k < masks.size(); ++k) masks[k] = float(mask_q[k]) / 8.0f;

    Detections dets;
    dets.count = D;
    dets.boxes = boxes.data();
    dets.scores = scores.data();
    dets.classes = classes.data();
    dets.mask_logits = masks.data();
    Fusion fusion(p);
    FusionResult out;
    // Twice with the same object: reused buffers must not leak state between frames.
    for (int rep = 0; rep < 2; ++rep) {
      fusion.run({sem.data(), hp, wp, C}, H, W, dets, out);
      REQUIRE(out.frame.class_map.rows == H);
      REQUIRE(out.frame.class_map.cols == W);
      int class_diff = 0, det_diff = 0, things = 0;
      for (int i = 0; i < H; ++i) {
        for (int j = 0; j < W; ++j) {
          const size_t q = size_t(i) * W + j;
          class_diff += out.frame.class_map.at<uint8_t>(i, j) != class_map[q];
          const int s = out.segment_map.at<int32_t>(i, j);
          const int d = s >= 0 ? out.detection[s] : -1;
          det_diff += d != det_map[q];
          things += det_map[q] >= 0;
        }
      }
      CHECK(class_diff == 0);
      CHECK(det_diff == 0);
      if (n == 0 || n == 1 || n == 3) CHECK(things > 0);  // the case exercises instances
    }
  }
}

TEST_CASE(
    "no detections: stuff from the semantic argmax, thing classes and small stuff become void") {
  // 4 x 6, classes: 0, 1 stuff; 2 thing. Columns 0-2 class 0, columns 3-4 class 2, column 5
  // class 1.
  Scene sc(4, 6, 3);
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 6; ++j) sc.logit(i, j, j < 3 ? 0 : (j < 5 ? 2 : 1)) = 1.0f;
  Fusion fusion(small_params(2, 1, 5));
  FusionResult out;
  fusion.run(sc.logits(), 4, 6, sc.dets(), out);
  CHECK(count(out.frame.class_map, 0) == 12);
  CHECK(count(out.frame.class_map, mopt::kVoidClass) ==
        12);  // 8 thing-class pixels + 4 of class 1 (< 5)
  REQUIRE(out.frame.segments.size() == 1);
  CHECK(out.frame.segments[0].class_id == 0);
  CHECK(out.frame.segments[0].area == 12);
  CHECK(out.frame.segments[0].box == cv::Rect2f(0, 0, 3, 4));
  CHECK(count(out.frame.track_map, 0) == 24);
}

TEST_CASE("one instance: wins its box where the fused logit beats stuff") {
  // 8 x 8, stuff logit 1 everywhere, thing logit 0. Box pixels 2..5 x 2..5 (x1=2, x2=6), mask logit
  // 1: B_d = 4, B_s = 0 -> (sigmoid(4) + 0.5) * 4 = 5.93 > 1 inside the box; outside the box
  // nothing.
  Scene sc(8, 8, 2);
  for (int i = 0; i < 8; ++i)
    for (int j = 0; j < 8; ++j) sc.logit(i, j, 0) = 1.0f;
  sc.add(2, 2, 6, 6, 0.9f, 0, 1.0f);
  Fusion fusion(small_params(1, 1, 1));
  FusionResult out;
  fusion.run(sc.logits(), 8, 8, sc.dets(), out);
  REQUIRE(out.frame.segments.size() == 2);
  CHECK(out.frame.segments[0].is_thing);
  CHECK(out.frame.segments[0].class_id == 1);
  CHECK(out.frame.segments[0].area == 16);
  CHECK(out.detection[0] == 0);
  CHECK(out.frame.segments[1].class_id == 0);
  CHECK(out.frame.segments[1].area == 48);
  CHECK(count(out.frame.class_map, 1) == 16);
  CHECK(out.frame.class_map.at<uint8_t>(2, 2) == 1);
  CHECK(out.frame.class_map.at<uint8_t>(5, 5) == 1);
  CHECK(out.frame.class_map.at<uint8_t>(6, 5) == 0);
  CHECK(out.frame.class_map.at<uint8_t>(1, 2) == 0);

  // A box edge at a pixel centre: x1 = 2.5 includes column 2 (centre 2.5 >= 2.5), x2 = 6.5
  // excludes 6.
  sc.boxes = {2.5f, 2.0f, 6.5f, 6.0f};
  fusion.run(sc.logits(), 8, 8, sc.dets(), out);
  CHECK(out.frame.class_map.at<uint8_t>(3, 2) == 1);
  CHECK(out.frame.class_map.at<uint8_t>(3, 5) == 1);
  CHECK(out.frame.class_map.at<uint8_t>(3, 6) == 0);

  // Strong stuff (logit 7 > 5.93) beats the instance everywhere: it has no pixel and is no segment.
  for (int i = 0; i < 8; ++i)
    for (int j = 0; j < 8; ++j) sc.logit(i, j, 0) = 7.0f;
  fusion.run(sc.logits(), 8, 8, sc.dets(), out);
  REQUIRE(out.frame.segments.size() == 1);
  CHECK_FALSE(out.frame.segments[0].is_thing);
}

TEST_CASE("overlap rule and score order") {
  // Two identical boxes: the higher score is kept, the other is more than 50% occupied and is
  // dropped.
  Scene sc(8, 8, 2);
  sc.add(0, 0, 4, 4, 0.7f, 0, 1.0f);
  sc.add(0, 0, 4, 4, 0.9f, 0, 1.0f);
  Fusion fusion(small_params(1, 1, 1));
  FusionResult out;
  fusion.run(sc.logits(), 8, 8, sc.dets(), out);
  REQUIRE(out.frame.segments.size() == 2);
  CHECK(out.detection[0] == 1);
  CHECK(out.frame.segments[0].area == 16);

  // Half overlap (ratio exactly 0.5, not > 0.5): both kept. The second wins only its own half (the
  // first wins the ties: same fused logit, earlier in score order).
  sc.boxes = {0, 0, 4, 4, 2, 0, 6, 4};
  fusion.run(sc.logits(), 8, 8, sc.dets(), out);
  REQUIRE(out.frame.segments.size() == 3);
  CHECK(out.detection[0] == 1);
  CHECK(out.frame.segments[0].area == 16);
  CHECK(out.detection[1] == 0);
  CHECK(out.frame.segments[1].area == 8);

  // overlap_thr 0.4: the second is dropped.
  FusionParams p = small_params(1, 1, 1);
  p.overlap_thr = 0.4f;
  Fusion strict(p);
  strict.run(sc.logits(), 8, 8, sc.dets(), out);
  CHECK(out.frame.segments.size() == 2);

  // Score <= u_p: not fused.
  sc.scores = {0.5f, 0.4f};
  fusion.run(sc.logits(), 8, 8, sc.dets(), out);
  CHECK(out.frame.segments.size() == 1);
}

TEST_CASE("degenerate: zero-area box is dropped") {
  Scene sc(8, 8, 2);
  sc.add(3, 3, 3, 6, 0.9f, 0, 5.0f);  // width 0
  sc.add(3, 6, 6, 2, 0.9f, 0, 5.0f);  // negative height
  Fusion fusion(small_params(1, 1, 1));
  FusionResult out;
  fusion.run(sc.logits(), 8, 8, sc.dets(), out);
  REQUIRE(out.frame.segments.size() == 1);
  CHECK_FALSE(out.frame.segments[0].is_thing);
  CHECK(out.frame.segments[0].area == 64);
}

TEST_CASE(
    "degenerate: an empty mask is kept, occupies nothing, and is a segment only if it wins "
    "pixels") {
  // Mask logit -1 (sigmoid < 0.5 everywhere: empty). B_d = -4; thing semantic logit 5:
  // (sigmoid(-4) + sigmoid(5)) * 1 = 1.011 > stuff 0, so it wins its 4x4 box.
  Scene sc(8, 8, 2);
  for (int i = 0; i < 8; ++i)
    for (int j = 0; j < 8; ++j) sc.logit(i, j, 1) = 5.0f;
  sc.add(0, 0, 4, 4, 0.9f, 0, -1.0f);
  sc.add(0, 0, 4, 4, 0.8f, 0,
         1.0f);  // same box, full mask: not blocked, the empty mask occupies nothing
  Fusion fusion(small_params(1, 1, 1));
  FusionResult out;
  fusion.run(sc.logits(), 8, 8, sc.dets(), out);
  // The full mask: (sigmoid(4) + sigmoid(5)) * 9 = 17.8 beats 1.011, so detection 1 takes the box,
  // and the empty one wins nothing and is no segment.
  REQUIRE(out.frame.segments.size() == 1);
  CHECK(out.detection[0] == 1);
  CHECK(out.frame.segments[0].area == 16);
  CHECK(count(out.frame.class_map, mopt::kVoidClass) ==
        48);  // thing argmax without instance -> void

  // Alone, the empty mask wins its box.
  sc.scores = {0.9f, 0.1f};
  fusion.run(sc.logits(), 8, 8, sc.dets(), out);
  REQUIRE(out.frame.segments.size() == 1);
  CHECK(out.detection[0] == 0);
  CHECK(out.frame.segments[0].area == 16);
}

TEST_CASE("degenerate: no stuff pixels, and no stuff classes") {
  Scene sc(6, 6, 3, 0.0f);
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < 6; ++j) sc.logit(i, j, 2) = 3.0f;  // thing argmax everywhere
  sc.add(1, 1, 3, 3, 0.9f, 0, 2.0f);
  Fusion fusion(small_params(2, 1, 1));
  FusionResult out;
  fusion.run(sc.logits(), 6, 6, sc.dets(), out);
  REQUIRE(out.frame.segments.size() == 1);
  CHECK(out.frame.segments[0].area == 4);
  CHECK(count(out.frame.class_map, mopt::kVoidClass) == 32);

  // num_stuff = 0: instances compete only with each other; the rest is void.
  Scene t(6, 6, 1, 0.0f);
  t.add(1, 1, 3, 3, 0.9f, 0, 2.0f);
  Fusion things_only(small_params(0, 1, 1));
  things_only.run(t.logits(), 6, 6, t.dets(), out);
  REQUIRE(out.frame.segments.size() == 1);
  CHECK(out.frame.segments[0].area == 4);
}

TEST_CASE("semantic logits are cropped, not resized") {
  // Padded 6 x 8 logits, frame 4 x 5: pixel (i, j) must read logits row i, column j of the padded
  // map.
  Scene sc(6, 8, 2);
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < 8; ++j) sc.logit(i, j, (i + j) % 2) = 1.0f;
  Fusion fusion(small_params(2, 0, 1));
  FusionResult out;
  fusion.run(sc.logits(), 4, 5, sc.dets(), out);
  REQUIRE(out.frame.class_map.rows == 4);
  REQUIRE(out.frame.class_map.cols == 5);
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 5; ++j) CHECK(out.frame.class_map.at<uint8_t>(i, j) == (i + j) % 2);
}

TEST_CASE("bad input is a mopt::Error") {
  Scene sc(4, 4, 2);
  Fusion fusion(small_params(1, 1, 1));
  FusionResult out;
  CHECK_THROWS_AS(fusion.run({sc.sem.data(), 4, 4, 3}, 4, 4, sc.dets(), out), mopt::Error);
  CHECK_THROWS_AS(fusion.run(sc.logits(), 5, 4, sc.dets(), out), mopt::Error);
  CHECK_THROWS_AS(fusion.run({nullptr, 4, 4, 2}, 4, 4, sc.dets(), out), mopt::Error);
  sc.add(0, 0, 2, 2, 0.9f, 1, 1.0f);  // label 1 with one thing class
  CHECK_THROWS_WITH(fusion.run(sc.logits(), 4, 4, sc.dets(), out),
                    Catch::Contains("detection 0") && Catch::Contains("thing label 1"));
  sc.classes[0] = 0;
  sc.boxes[2] = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_AS(fusion.run(sc.logits(), 4, 4, sc.dets(), out), mopt::Error);
  Detections missing = sc.dets();
  missing.mask_logits = nullptr;
  CHECK_THROWS_AS(fusion.run(sc.logits(), 4, 4, missing, out), mopt::Error);
}

TEST_CASE("post-op parameters from metadata and overrides") {
  mopt::PostopsParams p;
  mopt::apply_postops_params(p, {{"postops.u_p", 0.6}, {"u_a", 4096}, {"n_t", 5}, {"other", 1.0}});
  CHECK(p.fusion.u_p == Approx(0.6f));
  CHECK(p.fusion.min_stuff_area == 4096);
  CHECK(p.tracker.window == 5);
  mopt::apply_postops_override(p, "distance_gate=8");
  CHECK(p.tracker.distance_gate == 8.0f);
  mopt::apply_postops_override(p, "postops.mask_logit_scale=2.5");
  CHECK(p.fusion.mask_logit_scale == 2.5f);
  CHECK_THROWS_WITH(mopt::apply_postops_override(p, "u_q=1"),
                    Catch::Contains("unknown post-op parameter"));
  CHECK_THROWS_AS(mopt::apply_postops_override(p, "u_p"), mopt::Error);
  CHECK_THROWS_AS(mopt::apply_postops_override(p, "u_p=abc"), mopt::Error);
  CHECK_THROWS_AS(mopt::apply_postops_override(p, "n_t=0"), mopt::Error);
  CHECK_THROWS_AS(mopt::apply_postops_override(p, "u_a=1.5"), mopt::Error);
  CHECK_THROWS_AS(mopt::apply_postops_params(p, {{"postops.bogus", 1.0}}), mopt::Error);
  // An unknown key's message lists every key of the one table, the flags and kNN keys included.
  try {
    mopt::apply_postops_override(p, "u_q=1");
    FAIL("u_q was accepted");
  } catch (const mopt::Error& e) {
    const std::string msg = e.what();
    for (const auto& info : mopt::postops_param_info()) CHECK_THAT(msg, Catch::Contains(info.key));
    CHECK_THAT(msg, Catch::Contains("window_exact") && Catch::Contains("associate_before_fusion"));
  }
  CHECK(mopt::postops_param_info().size() == 15);
  // Each kind of range, with its message.
  CHECK_THROWS_WITH(mopt::apply_postops_override(p, "window_exact=2"),
                    Catch::Contains("must be 0 or 1"));
  CHECK_THROWS_WITH(mopt::apply_postops_override(p, "overlap_thr=1.5"),
                    Catch::Contains("must be in [0, 1]"));
  CHECK_THROWS_WITH(mopt::apply_postops_override(p, "mask_logit_scale=0"),
                    Catch::Contains("must be > 0"));
  CHECK_THROWS_WITH(mopt::apply_postops_override(p, "knn_window=4"),
                    Catch::Contains("must be odd"));
  CHECK_THROWS_WITH(mopt::apply_postops_override(p, "knn_k=226"),
                    Catch::Contains("must be an integer in [1, 225]"));
  mopt::apply_postops_override(p, "associate_before_fusion=1");
  mopt::apply_postops_override(p, "knn_window=7");
  mopt::apply_postops_override(p, "knn_cutoff=0.5");
  CHECK(p.tracker.associate_before_fusion);
  CHECK(p.knn.window == 7);
  CHECK(p.knn.cutoff == 0.5f);
}
