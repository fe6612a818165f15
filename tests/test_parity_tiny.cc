// Runtime vs PyTorch on the tiny PanopticTrackNet (committed fixtures in tests/fixtures/tiny,
// written by `python3 -m mopt_export.fixtures`, see docs/exporter.md). Dense outputs must match
// within 1e-4 of the tensor's max |torch| for the graph passes on and off, the reference kernels
// and every ISA of this CPU.
#include <catch2/catch.hpp>
#include <fstream>
#include <nlohmann/json.hpp>

#include "test_parity_util.h"

using namespace mopt;
using namespace mopt::test;

namespace {
const std::string kDir = std::string(MOPT_SOURCE_DIR) + "/tests/fixtures/tiny";
}

TEST_CASE("parity tiny: dense outputs match PyTorch for every kernel variant") {
  Fixtures fx(kDir);
  for (const auto& variant : all_variants(/*with_reference=*/true)) {
    INFO("variant " << variant.label);
    auto model = Model::load(kDir + "/graph.mopt", variant.options);
    Session session(model);
    run_on_image(session, fx);
    for (const auto& name : dense_names()) {
      INFO("tensor " << name);
      auto d = compare(session.output(name), fx.f32(name));
      report(variant.label, name, d.max_abs_diff, d.max_abs_ref);
      CHECK(d.shape_ok);
      CHECK(d.max_abs_diff <= 1e-4 * d.max_abs_ref);
    }
    CHECK(argmax_agreement(session.output("semantic_logits"), fx.f32("semantic_logits")) >= 0.9999);
  }
}

TEST_CASE("parity tiny: proposals, detections, masks and embeddings match PyTorch") {
  Fixtures fx(kDir);
  for (const auto& variant : all_variants(/*with_reference=*/true)) {
    INFO("variant " << variant.label);
    auto model = Model::load(kDir + "/graph.mopt", variant.options);
    Session session(model);
    run_on_image(session, fx);
    // Proposals and detections are sorted by score; near-equal scores may swap under the folded
    // BN's rounding, so counts must match exactly and values closely.
    for (const char* name : {"rpn.proposals", "rpn.scores", "det_boxes", "det_scores"}) {
      INFO("tensor " << name);
      auto d = compare(session.output(name), fx.f32(name));
      report(variant.label, name, d.max_abs_diff, d.max_abs_ref);
      CHECK(d.shape_ok);
      CHECK(d.max_abs_diff <= 1e-3 * d.max_abs_ref);
    }
    auto cls = session.output("det_classes");
    auto want = fx.i32("det_classes");
    REQUIRE(cls.num_elements() == static_cast<int64_t>(want.size()));
    for (size_t i = 0; i < want.size(); ++i) CHECK(cls.i32()[i] == want[i]);
    for (const char* name : {"mask_logits", "embeddings"}) {
      INFO("tensor " << name);
      auto d = compare(session.output(name), fx.f32(name));
      report(variant.label, name, d.max_abs_diff, d.max_abs_ref);
      CHECK(d.shape_ok);
      CHECK(d.max_abs_diff <= 1e-3 * d.max_abs_ref);
    }
  }
}

TEST_CASE("parity tiny: the fixtures describe a non-trivial graph") {
  // Guards the fixtures themselves: detections exist and the crop is real (60x120 inside 64x128).
  Fixtures fx(kDir);
  CHECK(fx.shape("det_boxes") == std::vector<int64_t>{20, 4});
  CHECK(fx.shape("semantic_logits") == std::vector<int64_t>{1, 60, 120, 14});
  CHECK(fx.shape("image") == std::vector<int64_t>{1, 64, 128, 3});
  auto model = Model::load(kDir + "/graph.mopt");
  const auto& info = model->info();
  CHECK(info.num_stuff() == 11);
  CHECK(info.num_thing() == 3);
  REQUIRE(info.inputs.size() == 1);
  CHECK(info.inputs[0].image_h == 60);
  CHECK(info.inputs[0].image_w == 120);
}
