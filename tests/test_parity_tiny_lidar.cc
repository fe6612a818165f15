// Runtime vs PyTorch on a tiny 5-channel (LiDAR) PanopticTrackNet at 64x256, whose semantic head
// has the stride-2 stem branch of LiDAR graphs. The fixtures are generated when the test runs, into
// <build>/parity_tiny_lidar, by `python3 -m mopt_export.fixtures` (a few seconds); nothing is
// committed. Bounds as in test_parity_tiny: dense outputs within 1e-4 of the tensor's max |torch|,
// the instance and tracking heads to issue 4's bounds, for the graph passes on and off, the
// reference kernels and every ISA of this CPU.
#include <catch2/catch.hpp>
#include <cstdlib>

#include "test_parity_util.h"

using namespace mopt;
using namespace mopt::test;

namespace {

std::string generate_tiny_lidar() {
  const std::string dir = std::string(MOPT_BINARY_DIR) + "/parity_tiny_lidar";
  const std::string cmd =
      "PYTHONPATH='" + std::string(MOPT_SOURCE_DIR) + "/exporter' MOPT_FB_PYTHON='" +
      std::string(MOPT_BINARY_DIR) + "/generated/python' " +
      "/usr/bin/python3 -m mopt_export.fixtures --arch tiny --classes semantickitti --size 256x64 "
      "--max-det 20 --random-seed 3 --input-seed 1 --out '" +
      dir + "' > '" + dir + ".log' 2>&1";
  INFO("command: " << cmd);
  REQUIRE(std::system(cmd.c_str()) == 0);
  return dir;
}

}  // namespace

TEST_CASE("parity tiny lidar: the stride-2 semantic head and the instance heads match PyTorch") {
  const std::string dir = generate_tiny_lidar();
  Fixtures fx(dir);
  CHECK(fx.manifest().at("config").at("semantic_stride").get<int>() == 2);
  CHECK(fx.shape("image") == std::vector<int64_t>{1, 64, 256, 5});
  for (const auto& variant : all_variants(/*with_reference=*/true)) {
    INFO("variant " << variant.label);
    auto model = Model::load(dir + "/graph.mopt", variant.options);
    Session session(model);
    run_on_image(session, fx);
    check_dense_outputs(session, fx, variant.label);
    auto rep = check_instance_outputs(session, fx, variant.label);
    CHECK(rep.proposals_swapped <= 2 * near_equal_pairs(fx.f32("rpn.scores"), 1e-5));
    CHECK(rep.detections_swapped <= 2 * near_equal_pairs(fx.f32("det_scores"), 1e-5));
  }
}
