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

TEST_CASE("parity tiny efficientps: mmdet v1 conventions match PyTorch for every kernel variant") {
  const std::string model = "--arch tiny --size 128x64 --random-seed 4";
  const std::string ckpt = std::string(MOPT_BINARY_DIR) + "/parity_tiny_efficientps/checkpoint.pt";
  const std::string dir = generate_fixtures(
      "parity_tiny_efficientps",
      model + " --max-det 20 --input-seed 2 --conventions efficientps --weights '" + ckpt + "'",
      "/usr/bin/python3 '" + std::string(MOPT_SOURCE_DIR) +
          "/exporter/tests/tools/efficientps_checkpoint.py' '" + ckpt + "' " + model);
  Fixtures fx(dir);
  CHECK(fx.manifest().at("config").at("conventions").get<std::string>() == "efficientps");
  // The cut to max_det and the per-class NMS are both exercised.
  const auto& det = fx.manifest().at("detection");
  CHECK(det.at("after_nms").get<int>() > det.at("returned").get<int>());
  CHECK(det.at("above_score_thresh").get<int>() > det.at("after_nms").get<int>());
  CHECK(Model::load(dir + "/graph.mopt")->info().inputs.at(0).mean ==
        std::vector<float>{106.433f, 116.617f, 119.559f});
  run_every_variant(
      dir + "/graph.mopt", fx, /*with_reference=*/true,
      [&](Session& session, const std::string& label) { check_all_outputs(session, fx, label); });
}
