// Proof that the shipped model works end to end: `mopt synth` writes held-out sequences (a seed
// the training data never used), `mopt run` runs graphs/models/ptn_tiny_vkitti2.mopt on it, `mopt
// eval
// --json` scores it, and the numbers must reach the thresholds below. A broken export, runtime
// kernel, fusion or tracker drops them far below (an untrained graph scores 0 here).
#include <catch2/catch.hpp>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "command_util.h"

namespace fs = std::filesystem;

namespace {

const fs::path kWork = fs::path(MOPT_BINARY_DIR) / "test-data" / "model_quality";
const fs::path kModel = fs::path(MOPT_SOURCE_DIR) / "graphs" / "models" / "ptn_tiny_vkitti2.mopt";

// What the test asserts, on the model card's held-out set (2 sequences, seed 777): the bar,
// sPTQ >= 0.60, PQ >= 0.60 and at most 2 ID switches per sequence (graphs/models/README.md has the
// measured numbers), plus two guards a little below the measured values so float differences
// between ISAs cannot flip them.
constexpr double kMinSptqEmbedding = 0.60;  // the bar; measured 0.641
constexpr double kMinPq = 0.60;             // the bar; measured 0.642 (both trackers)
constexpr int kMaxIdsPerSequence = 2;       // the bar; measured 0 / 1 (embedding tracker)
constexpr int kMinThingTp = 150;            // measured 159
constexpr double kMinSptqMaskIou = 0.60;    // measured 0.630; --tracker mask-iou

using Result = mopt::test::CommandResult;

Result sh(const std::string& cmd, const fs::path& dir) {
  return mopt::test::run_command(cmd, dir / "last_command.log");
}

std::string q(const fs::path& p) { return mopt::test::quote(p); }

// Writes the held-out set (seed 777, training used seed 1, at the size the graph was exported for;
// identical to the model card's), runs the model with `tracker` on both sequences and evaluates
// them together ("all") and one by one ("Scene01", "Scene02": the ID switches per sequence). Each
// tracker works in its own folder, so ctest -j can run both cases at once.
nlohmann::json run_and_eval(const std::string& tracker) {
  const std::string cli = MOPT_CLI;
  const fs::path base = kWork / tracker;
  fs::remove_all(base);
  fs::create_directories(base);
  const fs::path gt = base / "gt", pred = base / "pred";
  Result r = sh(
      cli + " synth --out " + q(gt) + " --sequences 2 --frames 24 --seed 777 --size 624x188", base);
  INFO(r.out);
  REQUIRE(r.code == 0);
  nlohmann::json result;
  for (const char* scene : {"Scene01", "Scene02"}) {
    r = sh(cli + " run " + q(kModel) + " --input " + q(gt / scene / "clone") + " --output " +
               q(pred / scene / "clone") + " --tracker " + tracker +
               " --progress none --no-overlay --no-segments",
           base);
    INFO(r.out);
    REQUIRE(r.code == 0);
  }
  auto evaluate = [&](const fs::path& g, const fs::path& p, const std::string& name, int frames) {
    const fs::path json = base / (name + ".json");
    Result e = sh(
        cli + " eval --gt " + q(g) + " --pred " + q(p) + " --json " + q(json) + " --quiet", base);
    INFO(e.out);
    REQUIRE(e.code == 0);
    std::ifstream in(json);
    nlohmann::json j = nlohmann::json::parse(in);
    REQUIRE(j.at("frames").get<int>() == frames);
    result[name] = j;
  };
  evaluate(gt, pred, "all", 48);
  for (const char* scene : {"Scene01", "Scene02"}) {
    // One sequence: a folder holding just that scene's ground truth and predictions.
    const fs::path one = base / (std::string("one_") + scene);
    fs::create_directories(one / "gt");
    fs::create_directories(one / "pred");
    fs::create_symlink(fs::absolute(gt / scene), one / "gt" / scene);
    fs::create_symlink(fs::absolute(pred / scene), one / "pred" / scene);
    evaluate(one / "gt", one / "pred", scene, 24);
  }
  return result;
}

}  // namespace

TEST_CASE("shipped model: quality on held-out synthetic sequences, embedding tracker") {
  REQUIRE(fs::exists(kModel));
  CHECK(fs::file_size(kModel) <= 30u * 1000u * 1000u);
  const nlohmann::json r = run_and_eval("embedding");
  const nlohmann::json& all = r.at("all");
  const double sptq = all.at("all").at("sPTQ").get<double>();
  const double pq = all.at("all").at("PQ").get<double>();
  const int ids1 = r.at("Scene01").at("all").at("IDS").get<int>();
  const int ids2 = r.at("Scene02").at("all").at("IDS").get<int>();
  INFO("sPTQ " << sptq << ", PQ " << pq << ", IDS " << ids1 << " / " << ids2 << ", PQ_Th "
               << all.at("PQ_Th").get<double>() << ", PQ_St " << all.at("PQ_St").get<double>());
  CHECK(sptq >= kMinSptqEmbedding);
  CHECK(pq >= kMinPq);
  CHECK(ids1 <= kMaxIdsPerSequence);
  CHECK(ids2 <= kMaxIdsPerSequence);
  CHECK(all.at("all").at("IDS").get<int>() == ids1 + ids2);
  // Things must be found, not only stuff: a dead instance head fails this.
  CHECK(all.at("things").at("TP").get<int>() >= kMinThingTp);
}

TEST_CASE("shipped model: quality on held-out synthetic sequences, mask-IoU tracker") {
  const nlohmann::json r = run_and_eval("mask-iou");
  const double sptq = r.at("all").at("all").at("sPTQ").get<double>();
  const double pq = r.at("all").at("all").at("PQ").get<double>();
  INFO("sPTQ " << sptq << ", PQ " << pq);
  CHECK(sptq >= kMinSptqMaskIou);
  CHECK(pq >= kMinPq);
}
