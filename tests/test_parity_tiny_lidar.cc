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

TEST_CASE("parity tiny lidar: the stride-2 semantic head and the instance heads match PyTorch") {
  const std::string dir = generate_fixtures(
      "parity_tiny_lidar",
      "--arch tiny --classes semantickitti --size 256x64 --max-det 20 --random-seed 3 "
      "--input-seed 1");
  Fixtures fx(dir);
  CHECK(fx.manifest().at("config").at("semantic_stride").get<int>() == 2);
  CHECK(fx.shape("image") == std::vector<int64_t>{1, 64, 256, 5});
  run_every_variant(
      dir + "/graph.mopt", fx, /*with_reference=*/true,
      [&](Session& session, const std::string& label) { check_all_outputs(session, fx, label); });
}
