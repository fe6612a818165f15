// The pairing of GT and predicted frames (eval/pairing.h).
#include <catch2/catch.hpp>
#include <string>
#include <vector>

#include "eval/pairing.h"

using namespace mopt::eval;

namespace {

template <class F>
std::string error_of(F f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST_CASE("pairing: by name and a missing prediction is named") {
  std::vector<FrameRef> gt = {{"s", 1, "g1", ""}, {"s", 2, "g2", ""}, {"s", 3, "g3", ""}};
  std::vector<FrameRef> pred = {{"s", 1, "p1", ""}, {"s", 3, "p3", ""}, {"s", 4, "p4", ""}};
  const std::string msg = error_of([&] { pair_frames(gt, pred, false); });
  CHECK(msg.find("no prediction for 1 GT frame(s): 's' frame 2 (g2)") != std::string::npos);
  const Pairing p = pair_frames(gt, pred, true);
  REQUIRE(p.pairs.size() == 3);
  CHECK(p.pairs[0].pred->path == "p1");
  CHECK(p.pairs[1].pred == nullptr);
  CHECK(p.pairs[2].pred->path == "p3");  // not shifted by the gap
  CHECK(p.missing == 1);
  CHECK(p.unpaired_predictions == 1);
  // One GT sequence and one predicted sequence with other names are paired, with a note.
  std::vector<FrameRef> pred2 = {
      {"other", 1, "q1", ""}, {"other", 2, "q2", ""}, {"other", 3, "q3", ""}};
  const Pairing p2 = pair_frames(gt, pred2, false);
  CHECK(p2.pairs[1].pred->path == "q2");
  CHECK(p2.notes.size() == 1);
}
