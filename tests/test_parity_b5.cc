// Runtime vs PyTorch on PanopticTrackNet-B5 at 384x1248 (the benchmark size). The fixtures (a ~165
// MB graph and the torch values) are generated when the test runs, into <build>/parity_b5, by
// `python3 -m mopt_export.fixtures`; nothing is committed. Slow (a B5 torch forward plus one
// runtime run per variant), so the test case is hidden ([.]) and registered in tests/python.cmake
// as `parity_b5` with the ctest label "slow": run it with `ctest -L slow`.
// Checks the dense outputs (1e-4 of max |torch|) and issue 4's bounds on the instance and tracking
// heads (proposals and detections: same counts and classes, boxes 1e-3 px, scores 1e-5; mask
// logits and embeddings 1e-4 of max |torch|). Rows of near-equal score (within 1e-5) may come in
// another order than torch's (its sort is not stable; at this size a few such pairs exist), so rows
// are paired by score, class and box before comparing (test_parity_util.h, match_rows).
#include <catch2/catch.hpp>
#include <cstdlib>
#include <fstream>

#include "test_parity_util.h"

using namespace mopt;
using namespace mopt::test;

namespace {

// MOPT_PARITY_B5_FIXTURES=<dir> reuses fixtures written earlier by the same command (saves the B5
// forward).
std::string generate_b5() {
  if (const char* reuse = std::getenv("MOPT_PARITY_B5_FIXTURES")) return reuse;
  return generate_fixtures(
      "parity_b5", "--arch b5 --classes vkitti2 --size 1248x384 --random-seed 0 --input-seed 0");
}

// Issue 4's bounds (boxes 1e-3 px, scores 1e-5, mask logits and embeddings 1e-4 of max |torch|).
const InstanceTolerance kB5Tolerance{};

}  // namespace

TEST_CASE(
    "parity b5 384x1248: dense and instance outputs match PyTorch with passes on/off and every ISA",
    "[.][slow]") {
  const std::string dir = generate_b5();
  Fixtures fx(dir);
  // More candidates than max_det: torchvision's post-processing without the cut keeps more than
  // max_det.
  const auto& det = fx.manifest().at("detection");
  const int max_det = det.at("max_det").get<int>();
  CHECK(max_det == 100);
  CHECK(det.at("after_nms").get<int>() > max_det);
  CHECK(fx.shape("det_boxes") == std::vector<int64_t>{max_det, 4});
  // The reference kernels are left out here (too slow at this size); test_parity_tiny covers them.
  for (const auto& variant : all_variants(/*with_reference=*/false)) {
    INFO("variant " << variant.label);
    auto model = Model::load(dir + "/graph.mopt", variant.options);
    Session session(model);
    run_on_image(session, fx);
    check_dense_outputs(session, fx, variant.label);
    CHECK(session.output("det_boxes").shape == std::vector<int64_t>{max_det, 4});
    auto rep = check_instance_outputs(session, fx, variant.label, kB5Tolerance);
    // Only rows of (near-)equal torch score may come in the other order (a pair counts twice).
    CHECK(rep.proposals_swapped <= 2 * near_equal_pairs(fx.f32("rpn.scores"), kB5Tolerance.score));
    CHECK(rep.detections_swapped <= 2 * near_equal_pairs(fx.f32("det_scores"), kB5Tolerance.score));
  }
}
