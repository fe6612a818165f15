// Runtime vs PyTorch on the tiny PanopticTrackNet (committed fixtures in tests/fixtures/tiny,
// written by `python3 -m mopt_export.fixtures`, see docs/exporter.md). Dense outputs must match
// within 1e-4 of the tensor's max |torch|; the instance and tracking heads to issue 4's bounds
// (boxes 1e-3 px, scores 1e-5, identical classes and counts, mask logits and embeddings 1e-4 of
// max |torch|), for the graph passes on and off, the reference kernels and every ISA of this CPU.
// tests/fixtures/tiny/no_detections holds the same model and input with a 0.9999 score threshold.
#include <catch2/catch.hpp>
#include <fstream>
#include <nlohmann/json.hpp>

#include "test_parity_util.h"

using namespace mopt;
using namespace mopt::test;

namespace {
const std::string kDir = std::string(MOPT_SOURCE_DIR) + "/tests/fixtures/tiny";
const std::string kNoDetDir = kDir + "/no_detections";
}  // namespace

TEST_CASE("parity tiny: dense outputs match PyTorch for every kernel variant") {
  Fixtures fx(kDir);
  run_every_variant(
      kDir + "/graph.mopt", fx, /*with_reference=*/true,
      [&](Session& session, const std::string& label) { check_dense_outputs(session, fx, label); });
}

TEST_CASE(
    "parity tiny: proposals, detections, masks and embeddings match PyTorch to issue 4's bounds") {
  Fixtures fx(kDir);
  run_every_variant(kDir + "/graph.mopt", fx, /*with_reference=*/true,
                    [&](Session& session, const std::string& label) {
                      auto rep = check_instance_outputs(session, fx, label);
                      // No equal scores in these fixtures: the order must be PyTorch's exactly.
                      CHECK(rep.proposals_swapped == 0);
                      CHECK(rep.detections_swapped == 0);
                    });
}

TEST_CASE("parity tiny: more candidates than max_det are cut to exactly max_det, as in PyTorch") {
  // The manifest's "detection" block is torchvision's post-processing without the max_det cut.
  Fixtures fx(kDir);
  const auto& det = fx.manifest().at("detection");
  const int max_det = det.at("max_det").get<int>();
  CHECK(max_det == 20);
  CHECK(fx.manifest().at("config").at("max_det").get<int>() == max_det);
  CHECK(det.at("after_nms").get<int>() == 93);  // candidates surviving score threshold and NMS
  CHECK(det.at("after_nms").get<int>() > max_det);
  CHECK(det.at("above_score_thresh").get<int>() == 340);
  CHECK(det.at("returned").get<int>() == max_det);
  CHECK(fx.shape("det_boxes") == std::vector<int64_t>{max_det, 4});
  run_every_variant(kDir + "/graph.mopt", fx, /*with_reference=*/true,
                    [&](Session& session, const std::string&) {
                      CHECK(session.output("det_boxes").shape == std::vector<int64_t>{max_det, 4});
                      CHECK(session.output("det_scores").shape == std::vector<int64_t>{max_det});
                      CHECK(session.output("det_classes").shape == std::vector<int64_t>{max_det});
                      CHECK(session.output("mask_logits").shape[0] == max_det);
                      CHECK(session.output("embeddings").shape[0] == max_det);
                      // The same max_det detections as PyTorch's (the 20 best of 93), in the same
                      // order.
                      auto d = compare(session.output("det_scores"), fx.f32("det_scores"));
                      CHECK(d.max_abs_diff <= 1e-5);
                    });
}

TEST_CASE("parity tiny: a frame with zero detections (score threshold 0.9999)") {
  Fixtures base(kDir);
  Fixtures fx(kNoDetDir);
  const auto& cfg = fx.manifest().at("config");
  const float thr = cfg.at("box_score_thresh").get<float>();
  CHECK(thr == Approx(0.9999f));
  // Same model and input as the base set; only the threshold differs.
  CHECK(fx.manifest().at("input_seed") == base.manifest().at("input_seed"));
  for (const char* key : {"arch", "input_h", "input_w", "max_det", "num_thing"})
    CHECK(cfg.at(key) == base.manifest().at("config").at(key));
  CHECK(fx.manifest().at("detection").at("returned").get<int>() == 0);
  CHECK(fx.manifest().at("detection").at("above_score_thresh").get<int>() == 0);
  // No candidate reaches the threshold: the best class score is well below it.
  CHECK(fx.manifest().at("detection").at("max_class_score").get<double>() < 0.99);
  CHECK(fx.shape("det_boxes") == std::vector<int64_t>{0, 4});
  CHECK(fx.shape("mask_logits") == std::vector<int64_t>{0, 28, 28, 1});
  CHECK(fx.shape("embeddings") == std::vector<int64_t>{0, 32});
  for (const auto& variant : all_variants(/*with_reference=*/true)) {
    INFO("variant " << variant.label);
    float previous = 0;
    auto model = load_with_score_threshold(kDir + "/graph.mopt", thr, variant.options, &previous);
    CHECK(previous == 0.5f);
    Session session(model);
    run_on_image(session, base);
    CHECK(session.output("det_boxes").shape == std::vector<int64_t>{0, 4});
    CHECK(session.output("det_scores").shape == std::vector<int64_t>{0});
    CHECK(session.output("det_classes").shape == std::vector<int64_t>{0});
    CHECK(session.output("mask_logits").shape == std::vector<int64_t>{0, 28, 28, 1});
    CHECK(session.output("embeddings").shape == std::vector<int64_t>{0, 32});
    check_instance_outputs(session, fx, variant.label + " (no detections)");
    // The dense part is unaffected by the threshold.
    for (const char* name : {"semantic_logits", "fpn.p4"}) {
      INFO("tensor " << name);
      auto d = compare(session.output(name), base.f32(name));
      report(variant.label + " (no detections)", name, d.max_abs_diff, d.max_abs_ref);
      CHECK(d.shape_ok);
      CHECK(d.max_abs_diff <= 1e-4 * d.max_abs_ref);
    }
  }
}

TEST_CASE("parity tiny: the fixtures describe a non-trivial graph") {
  // Guards the fixtures themselves: detections exist and the crop is real (60x120 inside 64x128).
  Fixtures fx(kDir);
  CHECK(fx.shape("det_boxes") == std::vector<int64_t>{20, 4});
  CHECK(fx.shape("semantic_logits") == std::vector<int64_t>{1, 60, 120, 14});
  CHECK(fx.shape("image") == std::vector<int64_t>{1, 64, 128, 3});
  CHECK(fx.shape("rpn.proposals")[0] > 100);
  auto model = Model::load(kDir + "/graph.mopt");
  const auto& info = model->info();
  CHECK(info.num_stuff() == 11);
  CHECK(info.num_thing() == 3);
  REQUIRE(info.inputs.size() == 1);
  CHECK(info.inputs[0].image_h == 60);
  CHECK(info.inputs[0].image_w == 120);
}
