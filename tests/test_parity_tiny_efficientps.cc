// Runtime vs PyTorch on a tiny camera PanopticTrackNet exported with `--conventions efficientps`
// from a synthetic checkpoint in EfficientPS's form
// (exporter/tests/tools/efficientps_checkpoint.py: EfficientPS names under "module.", no tracking
// head). The PyTorch side runs EfficientPS's instance-head procedure
// (exporter/mopt_export/mmdet_v1.py); the graph's AnchorProposals, MultiLevelRoIAlign and
// DetectionOutput carry convention LegacyPlusOne. Fixtures are generated into
// <build>/parity_tiny_efficientps when the test runs. Bounds as in test_parity_tiny: dense outputs
// within 1e-4 of max |torch|, boxes 1e-3 px, scores 1e-5, identical classes and counts, mask logits
// and embeddings 1e-4 of max |torch|, for every kernel variant.
#include <catch2/catch.hpp>
#include <cstdlib>
#include <nlohmann/json.hpp>

#include "test_parity_util.h"

using namespace mopt;
using namespace mopt::test;

namespace {

std::string generate_efficientps() {
  const std::string dir = std::string(MOPT_BINARY_DIR) + "/parity_tiny_efficientps";
  const std::string src = MOPT_SOURCE_DIR;
  const std::string env = "PYTHONPATH='" + src + "/exporter' MOPT_FB_PYTHON='" +
                          std::string(MOPT_BINARY_DIR) + "/generated/python' ";
  const std::string model = " --arch tiny --size 128x64 --random-seed 4";
  const std::string cmd = "mkdir -p '" + dir + "' && " + env + "/usr/bin/python3 '" + src +
                          "/exporter/tests/tools/efficientps_checkpoint.py' '" + dir +
                          "/checkpoint.pt'" + model + " && " + env +
                          "/usr/bin/python3 -m mopt_export.fixtures" + model +
                          " --max-det 20 --input-seed 2 --conventions efficientps --weights '" +
                          dir + "/checkpoint.pt' --out '" + dir + "' > '" + dir + ".log' 2>&1";
  INFO("command: " << cmd);
  REQUIRE(std::system(cmd.c_str()) == 0);
  return dir;
}

}  // namespace

TEST_CASE("parity tiny efficientps: mmdet v1 conventions match PyTorch for every kernel variant") {
  const std::string dir = generate_efficientps();
  Fixtures fx(dir);
  CHECK(fx.manifest().at("config").at("conventions").get<std::string>() == "efficientps");
  // The cut to max_det and the per-class NMS are both exercised.
  const auto& det = fx.manifest().at("detection");
  CHECK(det.at("after_nms").get<int>() > det.at("returned").get<int>());
  CHECK(det.at("above_score_thresh").get<int>() > det.at("after_nms").get<int>());
  for (const auto& variant : all_variants(/*with_reference=*/true)) {
    INFO("variant " << variant.label);
    auto model = Model::load(dir + "/graph.mopt", variant.options);
    const auto& in = model->info().inputs.at(0);
    CHECK(in.mean == std::vector<float>{106.433f, 116.617f, 119.559f});
    Session session(model);
    run_on_image(session, fx);
    check_dense_outputs(session, fx, variant.label);
    auto rep = check_instance_outputs(session, fx, variant.label);
    CHECK(rep.proposals_swapped <= 2 * near_equal_pairs(fx.f32("rpn.scores"), 1e-5));
    CHECK(rep.detections_swapped <= 2 * near_equal_pairs(fx.f32("det_scores"), 1e-5));
  }
}
