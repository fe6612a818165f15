// Hand-computed metric cases. Frames are single rows; each pixel is written as class*1000+track, -1
// = void.
#include <omp.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <string>
#include <vector>

#include "eval/metrics.h"
#include "mopt/error.h"

using mopt::PanopticFrame;
using namespace mopt::eval;
using namespace mopt::datasets;

namespace {

// 0 road (stuff), 1 car (thing), 2 van (thing).
ClassSet test_classes() {
  ClassInfo road{0, "road", false, {1, 1, 1}};
  ClassInfo car{1, "car", true, {2, 2, 2}};
  ClassInfo van{2, "van", true, {3, 3, 3}};
  return ClassSet("test", {road, car, van});
}

PanopticFrame row(const std::vector<int>& px) {
  PanopticFrame f;
  f.class_map = cv::Mat(1, static_cast<int>(px.size()), CV_8UC1);
  f.track_map = cv::Mat(1, static_cast<int>(px.size()), CV_32SC1);
  for (size_t i = 0; i < px.size(); ++i) {
    f.class_map.at<uint8_t>(0, static_cast<int>(i)) =
        px[i] < 0 ? mopt::kVoidClass : static_cast<uint8_t>(px[i] / 1000);
    f.track_map.at<int32_t>(0, static_cast<int>(i)) = px[i] < 0 ? 0 : px[i] % 1000;
  }
  return f;
}

const int V = -1;
const int R = 0;  // road

Options opts(IdsMode mode = IdsMode::kLastMatched) {
  Options o;
  o.ids_mode = mode;
  o.vpq_k = {0, 1, 2};
  o.vpq_stride = 1;
  return o;
}

}  // namespace

TEST_CASE("eval: an ID switch costs 1 in PTQ and the IoU in sPTQ") {
  Evaluator ev(test_classes(), opts());
  const auto gt = row({1001, 1001, 1001, 1001, R, R});
  ev.add_frame("s", 0, gt, row({1005, 1005, 1005, 1005, R, R}));
  ev.add_frame("s", 1, gt, row({1005, 1005, 1005, 1005, R, R}));
  ev.add_frame("s", 2, gt, row({1007, 1007, 1007, R, R, R}));  // IoU car 3/4, road 2/3
  const Results r = ev.finish();
  const auto& car = r.classes[1];
  CHECK(car.stats.tp == 3);
  CHECK(car.stats.fp == 0);
  CHECK(car.stats.fn == 0);
  CHECK(car.stats.ids == 1);
  CHECK(car.stats.sids == Approx(0.75));
  CHECK(car.pq == Approx(2.75 / 3));
  CHECK(car.ptq == Approx(1.75 / 3));
  CHECK(car.sptq == Approx(2.0 / 3));
  CHECK(car.motsa == Approx(2.0 / 3));
  CHECK(car.smotsa == Approx(1.75 / 3));
  CHECK(car.motsp == Approx(2.75 / 3));
  CHECK(car.iou == Approx(11.0 / 12));
  const auto& road = r.classes[0];
  CHECK(road.pq == Approx(8.0 / 9));
  CHECK(road.ptq == Approx(8.0 / 9));
  CHECK(road.iou == Approx(6.0 / 7));
  CHECK_FALSE(r.classes[2].present);  // van: absent, left out of the means
  CHECK(r.all.num_classes == 2);
  CHECK(r.all.ptq == Approx((8.0 / 9 + 1.75 / 3) / 2));
  CHECK(r.all.sptq == Approx((8.0 / 9 + 2.0 / 3) / 2));
  CHECK(r.things.ptq == Approx(1.75 / 3));
  CHECK(r.stuff.pq == Approx(8.0 / 9));
  CHECK(r.things.smotsa == Approx(1.75 / 3));
  CHECK(r.all.miou == Approx((11.0 / 12 + 6.0 / 7) / 2));
  // STQ: car1 tube 12 px; predicted tubes car5 (8 px, overlap 8) and car7 (3 px, overlap 3).
  CHECK(r.aq == Approx(73.0 / 144));
  CHECK(r.stq_sq == Approx((11.0 / 12 + 6.0 / 7) / 2));
  CHECK(r.stq == Approx(0.6705307165));
  // VPQ with stride 1: k=0 is PQ; k=1 windows {0,1},{1,2}; k=2 window {0,1,2}.
  REQUIRE(r.vpq.size() == 3);
  CHECK(r.vpq[0].all == Approx((8.0 / 9 + 2.75 / 3) / 2));
  CHECK(r.vpq[1].windows == 2);
  CHECK(r.vpq[1].per_class[1] == Approx(0.4));
  CHECK(r.vpq[1].per_class[0] == Approx(0.9));
  CHECK(r.vpq[1].all == Approx(0.65));
  CHECK(r.vpq[2].windows == 1);
  CHECK(r.vpq[2].per_class[1] == Approx(4.0 / 9));
  CHECK(r.vpq[2].per_class[0] == Approx(6.0 / 7));
}

TEST_CASE("eval: a lost and re-found track with last-matched and consecutive ID switches") {
  const auto gt = row({1001, 1001, R, R});
  for (IdsMode mode : {IdsMode::kLastMatched, IdsMode::kConsecutive}) {
    Evaluator ev(test_classes(), opts(mode));
    ev.add_frame("s", 0, gt, row({1005, 1005, R, R}));
    ev.add_frame("s", 1, gt, row({V, V, R, R}));  // lost: FN, the last matched id stays 5
    ev.add_frame("s", 2, gt, row({1009, 1009, R, R}));
    ev.add_frame("s", 3, gt, row({1009, 1009, R, R}));
    const Results r = ev.finish();
    const auto& car = r.classes[1];
    CHECK(car.stats.tp == 3);
    CHECK(car.stats.fn == 1);
    CHECK(car.stats.fp == 0);
    if (mode == IdsMode::kLastMatched) {
      CHECK(car.stats.ids == 1);  // 9 differs from the last matched id 5, across the gap
      CHECK(car.ptq == Approx(2.0 / 3.5));
      CHECK(car.motsa == Approx(2.0 / 4));
    } else {
      CHECK(car.stats.ids == 0);  // frame 1 was not matched, so frame 2 has no predecessor
      CHECK(car.ptq == Approx(3.0 / 3.5));
      CHECK(car.motsa == Approx(3.0 / 4));
    }
  }
  // Re-found with the same id: no switch.
  Evaluator ev(test_classes(), opts());
  ev.add_frame("s", 0, gt, row({1005, 1005, R, R}));
  ev.add_frame("s", 1, gt, row({V, V, R, R}));
  ev.add_frame("s", 2, gt, row({1005, 1005, R, R}));
  CHECK(ev.finish().classes[1].stats.ids == 0);
}

TEST_CASE(
    "eval: GT void does not count against a prediction and mostly-void predictions are not FPs") {
  Evaluator ev(test_classes(), opts());
  // road pred {0,1,5} on GT road {0,1}: pixel 5 is void, so IoU = 2/2. car3 lies fully on void.
  ev.add_frame("s", 0, row({R, R, V, V, V, V}), row({R, R, 1003, 1003, 1003, R}));
  Results r = ev.finish();
  CHECK(r.classes[0].stats.tp == 1);
  CHECK(r.classes[0].stats.iou_sum == Approx(1.0));
  CHECK(r.classes[1].stats.fp == 0);
  CHECK(r.all.num_classes == 1);
  CHECK(r.all.pq == Approx(1.0));

  // Exactly half on void is still an FP (the rule is "> 0.5").
  Evaluator ev2(test_classes(), opts());
  ev2.add_frame("s", 0, row({R, R, R, R, V, V}), row({R, R, R, 1003, 1003, 1003}));
  r = ev2.finish();
  CHECK(r.classes[1].stats.fp == 0);  // 2 of 3 on void
  Evaluator ev3(test_classes(), opts());
  ev3.add_frame("s", 0, row({R, R, R, R, R, R, V, V}), row({R, R, R, R, 1003, 1003, 1003, 1003}));
  r = ev3.finish();
  CHECK(r.classes[1].stats.fp == 1);  // 2 of 4 on void
  CHECK(r.classes[1].pq == Approx(0.0));
  CHECK(r.classes[0].stats.tp == 1);  // road 4/6
}

TEST_CASE("eval: IoU of exactly 0.5 does not match unless inclusive matching is asked for") {
  const auto gt = row({1001, 1001, 1001, 1001, R, R, R, R});
  const auto pred = row({1002, 1002, R, R, R, R, R, R});  // car IoU 2/4, road IoU 4/6
  Evaluator strict(test_classes(), opts());
  strict.add_frame("s", 0, gt, pred);
  Results r = strict.finish();
  CHECK(r.classes[1].stats.tp == 0);
  CHECK(r.classes[1].stats.fp == 1);
  CHECK(r.classes[1].stats.fn == 1);
  CHECK(r.classes[1].pq == Approx(0.0));
  Options o = opts();
  o.iou_inclusive = true;
  Evaluator incl(test_classes(), o);
  incl.add_frame("s", 0, gt, pred);
  r = incl.finish();
  CHECK(r.classes[1].stats.tp == 1);
  CHECK(r.classes[1].pq == Approx(0.5));
  CHECK(r.classes[0].pq == Approx(4.0 / 6));
}

TEST_CASE("eval: two sequences keep separate trajectories") {
  Evaluator ev(test_classes(), opts());
  const auto gt = row({1001, 1001, R, R});
  ev.add_frame("a", 0, gt, row({1005, 1005, R, R}));
  ev.add_frame("b", 0, gt, row({1006, 1006, R, R}));  // same GT id, other sequence: no switch
  ev.add_frame("a", 1, gt, row({1005, 1005, R, R}));
  ev.add_frame("b", 1, gt, row({1007, 1007, R, R}));  // a real switch in b
  const Results r = ev.finish();
  CHECK(r.sequences == 2);
  CHECK(r.frames == 4);
  CHECK(r.classes[1].stats.tp == 4);
  CHECK(r.classes[1].stats.ids == 1);
  // STQ: tube b/car1 splits 2+2 between ids 6 and 7 -> (2*2/4 + 2*2/4)/4 = 0.5; tube a is 1.
  CHECK(r.aq == Approx(0.75));
  // Frames out of order inside a sequence are refused.
  CHECK_THROWS_AS(ev.add_frame("a", 1, gt, gt), mopt::Error);
}

TEST_CASE("eval: empty frames") {
  Evaluator ev(test_classes(), opts());
  ev.add_frame("s", 0, row({V, V, V}), row({V, V, V}));
  Results r = ev.finish();
  CHECK(r.frames == 1);
  CHECK(r.all.num_classes == 0);
  CHECK(r.all.pq == 0.0);
  CHECK(r.stq == 0.0);
  // An empty prediction: every GT segment is an FN.
  Evaluator ev2(test_classes(), opts());
  ev2.add_frame("s", 0, row({R, 1001, 1001}), row({V, V, V}));
  r = ev2.finish();
  CHECK(r.classes[0].stats.fn == 1);
  CHECK(r.classes[1].stats.fn == 1);
  CHECK(r.classes[1].motsa == Approx(0.0));
  CHECK(r.all.num_classes == 2);
  CHECK(r.all.miou == Approx(0.0));
}

TEST_CASE(
    "eval: a class present only in the predictions counts as 0 and absent classes are left out") {
  Options o = opts();
  Evaluator ev(test_classes(), o);
  ev.add_frame("s", 0, row({R, R, R, R, R, R}), row({R, R, R, R, 2001, 2001}));
  Results r = ev.finish();
  CHECK(r.classes[2].stats.fp == 1);
  CHECK(r.classes[2].present);
  CHECK_FALSE(r.classes[1].present);
  CHECK(r.all.num_classes == 2);
  CHECK(r.all.pq == Approx((4.0 / 6) / 2));
  CHECK(r.things.motsa == 0.0);  // no thing class has GT
  CHECK(r.all.miou == Approx((4.0 / 6 + 0.0) / 2));
  o.absent_as_zero = true;
  Evaluator ev2(test_classes(), o);
  ev2.add_frame("s", 0, row({R, R, R, R, R, R}), row({R, R, R, R, 2001, 2001}));
  r = ev2.finish();
  CHECK(r.all.num_classes == 3);
  CHECK(r.all.pq == Approx((4.0 / 6) / 3));
  CHECK(r.all.miou == Approx((4.0 / 6) / 3));
}

TEST_CASE("eval: a fragmented prediction gives one TP and one FP") {
  Evaluator ev(test_classes(), opts());
  ev.add_frame("s", 0, row({1001, 1001, 1001, 1001, 1001, 1001, R, R}),
               row({1004, 1004, 1004, 1004, 1005, 1005, R, R}));
  const Results r = ev.finish();
  const auto& car = r.classes[1];
  CHECK(car.stats.tp == 1);
  CHECK(car.stats.fp == 1);
  CHECK(car.stats.fn == 0);
  CHECK(car.stats.iou_sum == Approx(4.0 / 6));
  CHECK(car.pq == Approx((4.0 / 6) / 1.5));
  CHECK(car.sq == Approx(4.0 / 6));
  CHECK(car.rq == Approx(1.0 / 1.5));
  CHECK(car.motsa == Approx(0.0));  // (1 - 1 - 0) / 1
}

TEST_CASE("eval: GT thing pixels without a track id are void for segments (crowd)") {
  Evaluator ev(test_classes(), opts());
  // GT car pixels 2,3 have track 0; the prediction covering them is not an FP.
  ev.add_frame("s", 0, row({R, R, 1000, 1000}), row({R, R, 1002, 1002}));
  const Results r = ev.finish();
  CHECK(r.classes[1].stats.fp == 0);
  CHECK(r.classes[1].stats.fn == 0);
  CHECK(r.classes[1].iou == Approx(1.0));  // the class IoU still counts those pixels
}

TEST_CASE("eval: bad input is refused with a message naming the frame") {
  Evaluator ev(test_classes(), opts());
  try {
    ev.add_frame("seqA", 7, row({R, R}), row({R, 9000}));
    FAIL("no error");
  } catch (const mopt::Error& e) {
    const std::string msg = e.what();
    CHECK(msg.find("seqA") != std::string::npos);
    CHECK(msg.find("frame 7") != std::string::npos);
    CHECK(msg.find("class id 9") != std::string::npos);
  }
  CHECK_THROWS_AS(ev.add_frame("s", 0, row({R, R}), row({R, R, R})), mopt::Error);
  PanopticFrame neg = row({1001, 1001});
  neg.track_map.at<int32_t>(0, 0) = -4;
  CHECK_THROWS_AS(ev.add_frame("s", 1, neg, neg), mopt::Error);
  Options o;
  o.vpq_k = {3};
  CHECK_THROWS_AS(Evaluator(test_classes(), o), mopt::Error);
}

TEST_CASE("eval: count_pairs gives the same counts with one thread and several") {
  cv::Mat cls(64, 97, CV_8UC1), trk(64, 97, CV_32SC1);
  cv::RNG rng(3);
  for (int y = 0; y < cls.rows; ++y)
    for (int x = 0; x < cls.cols; ++x) {
      cls.at<uint8_t>(y, x) = static_cast<uint8_t>((x / 10 + y / 9) % 3);
      trk.at<int32_t>(y, x) = (x / 13) % 4;
    }
  PanopticFrame a{cls, trk, {}};
  PanopticFrame b{cls.t().t(), (trk + 1).t().t(), {}};
  cv::flip(b.class_map, b.class_map, 1);
  omp_set_num_threads(1);
  const auto p1 = count_pairs(a, b, test_classes(), "t");
  omp_set_num_threads(2);
  const auto p2 = count_pairs(a, b, test_classes(), "t");
  REQUIRE(p1.size() == p2.size());
  for (size_t i = 0; i < p1.size(); ++i) {
    CHECK(p1[i].gt == p2[i].gt);
    CHECK(p1[i].pred == p2[i].pred);
    CHECK(p1[i].pixels == p2[i].pixels);
  }
  int64_t total = 0;
  for (const auto& p : p1) total += p.pixels;
  CHECK(total == 64 * 97);
  // A brute-force count of one pair: GT (class 1, track 2) against prediction (class 1, track 3).
  int64_t brute = 0;
  for (int y = 0; y < cls.rows; ++y)
    for (int x = 0; x < cls.cols; ++x)
      brute += a.class_map.at<uint8_t>(y, x) == 1 && a.track_map.at<int32_t>(y, x) == 2 &&
               b.class_map.at<uint8_t>(y, x) == 1 && b.track_map.at<int32_t>(y, x) == 3;
  int64_t counted = 0;
  for (const auto& p : p1)
    if (p.gt == seg_key(1, 2) && p.pred == seg_key(1, 3)) counted = p.pixels;
  CHECK(brute > 0);
  CHECK(counted == brute);
  for (const auto& p : p1)
    if (key_class(p.gt) == 0) CHECK(key_track(p.gt) == 0);  // stuff carries no track id
}

TEST_CASE("eval: LSTQ with class-agnostic predicted tubes and the per-scan min_points filter") {
  // Classes 0 road, 1 car, 2 van. GT car 1 and van 1 share the instance id: two tubes A, B.
  //        p0    p1    p2    p3    p4    p5    p6    p7
  // GT 0:  car1  car1  car1  car1  van1  van1  road  void
  // Pr 0:  c7    c7    c7    road  v8    v8    c7    c7
  // GT 1:  car1  car1  van1  road  road  road
  // Pr 1:  v7    v7    v8    road  road  c9
  // min_points 1: van1 has 1 point in scan 1 (not > 1) and is left out there.
  // GT void (scan 0 p7) is dropped. Predicted tubes by id alone over non-void GT:
  //   |7| = 4 (scan 0: p0 p1 p2 p6) + 2 (scan 1, as van) = 6, |8| = 2 + 1 = 3, |9| = 1.
  //   |A| = 4 + 2 = 6, |B| = 2.  A∩7 = 3 + 2 = 5, B∩8 = 2.
  // S_assoc = [ (1/6)·5·5/(6+6-5) + (1/2)·2·2/(3+2-2) ] / 2 = (25/42 + 2/3) / 2 = 53/84.
  // S_cls (point IoU, GT void left out): road TP 2, FN 2 (s0p6, s1p5), FP 1 (s0p3) -> 2/5;
  //   car TP 3, FN 3 (s0p3, s1p0, s1p1), FP 2 (s0p6, s1p5) -> 3/8; van TP 3, FP 2 -> 3/5.
  //   mIoU = (2/5 + 3/8 + 3/5) / 3 = 11/24.  LSTQ = sqrt(53/84 · 11/24) = 0.537761.
  const std::vector<int> g0 = {1001, 1001, 1001, 1001, 2001, 2001, R, V};
  const std::vector<int> p0 = {1007, 1007, 1007, R, 2008, 2008, 1007, 1007};
  const std::vector<int> g1 = {1001, 1001, 2001, R, R, R};
  const std::vector<int> p1 = {2007, 2007, 2008, R, R, 1009};
  Options o = opts();
  o.lstq_min_points = 1;
  Evaluator ev(test_classes(), o);
  ev.add_frame("s", 0, row(g0), row(p0));
  ev.add_frame("s", 1, row(g1), row(p1));
  Results r = ev.finish();
  CHECK(r.lstq_tubes == 2);
  CHECK(r.lstq_assoc == Approx(53.0 / 84));
  CHECK(r.lstq_cls == Approx(11.0 / 24));
  CHECK(r.lstq == Approx(std::sqrt(53.0 / 84 * 11.0 / 24)));
  CHECK(r.lstq == Approx(0.537761).epsilon(1e-5));
  CHECK(r.classes[1].lstq_assoc == Approx(25.0 / 42));
  CHECK(r.classes[2].lstq_assoc == Approx(2.0 / 3));
  CHECK(r.lstq_cls == Approx(r.stq_sq));
  // min_points 0 keeps van1's scan-1 point: |B| = 3, B∩8 = 3 -> (1/3)·3·3/3 = 1;
  // S_assoc = (25/42 + 1) / 2 = 67/84.
  o.lstq_min_points = 0;
  Evaluator ev0(test_classes(), o);
  ev0.add_frame("s", 0, row(g0), row(p0));
  ev0.add_frame("s", 1, row(g1), row(p1));
  r = ev0.finish();
  CHECK(r.lstq_assoc == Approx(67.0 / 84));
  // The default (30) drops every instance here: no tubes, S_assoc 0.
  Evaluator ev30(test_classes(), opts());
  ev30.add_frame("s", 0, row(g0), row(p0));
  r = ev30.finish();
  CHECK(r.lstq_tubes == 0);
  CHECK(r.lstq == 0.0);
}

TEST_CASE("eval: LSTQ sums tubes over sequences and crowd points count in predicted tubes") {
  Options o = opts();
  o.lstq_min_points = 0;
  Evaluator ev(test_classes(), o);
  // Sequence a: one perfect tube -> 1. Sequence b: GT car 1 on p0 p1, crowd (car, track 0) on
  // p2 p3, predicted car 3 on all four: |p| = 4 (crowd counts, as in 4D-PLS), TPA = 2 ->
  // (1/2)·2·2/(4+2-2) = 1/2. The same predicted id in a and b is two tubes.
  // S_assoc = (1 + 1/2) / 2 = 3/4; S_cls = car IoU 1; LSTQ = sqrt(3/4) = 0.866025.
  // STQ leaves crowd out of the predicted tube: its AQ is (1 + 1) / 2 = 1.
  ev.add_frame("a", 0, row({1001, 1001}), row({1003, 1003}));
  ev.add_frame("b", 0, row({1001, 1001, 1000, 1000}), row({1003, 1003, 1003, 1003}));
  const Results r = ev.finish();
  CHECK(r.lstq_tubes == 2);
  CHECK(r.lstq_assoc == Approx(0.75));
  CHECK(r.lstq_cls == Approx(1.0));
  CHECK(r.lstq == Approx(0.866025).epsilon(1e-5));
  CHECK(r.aq == Approx(1.0));
}

TEST_CASE("point clouds: thing segments under min_points become void on both sides") {
  // 1 x 10 scan, classes 0 road (stuff), 1 car, 2 van (things). GT: road 0..3, car track 1 on
  // 4..8 (5 points), van track 2 on 9 (1 point). Prediction: road 0..3, car track 5 on 4..7 (4
  // points), van track 6 on 8..9 (2 points).
  const ClassSet three("three",
                       {{0, "road", false, {}}, {1, "car", true, {}}, {2, "van", true, {}}});
  auto frame = [](std::vector<int> cls, std::vector<int> trk) {
    PanopticFrame f;
    f.class_map.create(1, static_cast<int>(cls.size()), CV_8UC1);
    f.track_map.create(1, static_cast<int>(cls.size()), CV_32SC1);
    for (size_t i = 0; i < cls.size(); ++i) {
      f.class_map.at<uint8_t>(0, static_cast<int>(i)) = static_cast<uint8_t>(cls[i]);
      f.track_map.at<int32_t>(0, static_cast<int>(i)) = trk[i];
    }
    return f;
  };
  PanopticFrame gt = frame({0, 0, 0, 0, 1, 1, 1, 1, 1, 2}, {0, 0, 0, 0, 1, 1, 1, 1, 1, 2});
  PanopticFrame pred = frame({0, 0, 0, 0, 1, 1, 1, 1, 2, 2}, {0, 0, 0, 0, 5, 5, 5, 5, 6, 6});
  drop_small_things(gt, three, 2);
  drop_small_things(pred, three, 2);
  // The 1-point GT van is void now; the 2-point predicted van stays.
  CHECK(gt.class_map.at<uint8_t>(0, 9) == mopt::kVoidClass);
  CHECK(gt.track_map.at<int32_t>(0, 9) == 0);
  CHECK(pred.class_map.at<uint8_t>(0, 9) == 2);
  // Matching: car IoU 4/5 (TP); the predicted van lies half on the GT car (point 8) and half on
  // GT void (point 9): not mostly on void, so it is an FP; road TP.
  std::vector<ClassStats> stats(3);
  match_segments(count_pairs(gt, pred, three, "f"), Options{}, stats, nullptr);
  CHECK(stats[1].tp == 1);
  CHECK(stats[1].iou_sum == Approx(0.8));
  CHECK(stats[2].fp == 1);
  CHECK(stats[2].fn == 0);
  drop_small_things(pred, three, 3);  // now the 2-point van goes too: no FP at all
  std::vector<ClassStats> stats3(3);
  match_segments(count_pairs(gt, pred, three, "f"), Options{}, stats3, nullptr);
  CHECK(stats3[2].fp == 0);
}

// deeplab2's STQ: predicted void on a labelled pixel is a class of its own with IoU 0 in SQ (its
// column of the confusion matrix stays; the GT-void row goes). mIoU and LSTQ's S_cls leave it out.
TEST_CASE("eval: STQ's SQ counts predicted void on labelled pixels as a class with IoU 0") {
  Evaluator ev(test_classes(), opts());
  // GT: 4 car (track 1), 4 road, 2 void. Prediction: car on 3 of the car pixels, void on the 4th,
  // road on the 4 road pixels and on both GT-void pixels (dropped with the GT-void row).
  ev.add_frame("s", 0, row({1001, 1001, 1001, 1001, R, R, R, R, V, V}),
               row({1003, 1003, 1003, V, R, R, R, R, R, R}));
  const Results r = ev.finish();
  // car IoU 3/4 (TP 3, FN 1), road IoU 4/4: mIoU 7/8. SQ: (3/4 + 1 + 0) / 3 = 7/12.
  CHECK(r.all.miou == Approx(7.0 / 8));
  CHECK(r.stq_sq == Approx(7.0 / 12));
  CHECK(r.lstq_cls == Approx(7.0 / 8));
  // AQ: the car tube (4 px) and the predicted car3 tube (3 px) overlap 3: (1/4) 3 (3/4) = 9/16.
  CHECK(r.aq == Approx(9.0 / 16));
  CHECK(r.stq == Approx(std::sqrt(9.0 / 16 * 7.0 / 12)));
  // Without predicted void on labelled pixels SQ is the mIoU.
  Evaluator ev2(test_classes(), opts());
  ev2.add_frame("s", 0, row({1001, 1001, 1001, 1001, R, R, R, R, V, V}),
                row({1003, 1003, 1003, R, R, R, R, R, V, V}));
  const Results r2 = ev2.finish();
  CHECK(r2.stq_sq == Approx(r2.all.miou));
}

// HOTA and IDF1 (TrackEval's definitions, docs/eval.md). Every case has one GT car track of 4
// pixels per frame; the expected numbers are worked out in the comments.
TEST_CASE("eval: HOTA and IDF1 with one ID switch") {
  // Predicted id 5 on frames 0-1 and id 7 on frames 2-3, each exactly on the GT: IoU 1.
  // gt count 4, pred counts 2 and 2; every frame matches, TP 4, FN 0, FP 0 at every alpha: DetA 1.
  // AssA = (2 * 2/(4+2-2) + 2 * 2/(4+2-2)) / 4 = 0.5, HOTA = sqrt(0.5), LocA 1.
  // IDF1: the best id pairing shares 2 frames: IDTP 2, IDFN 2, IDFP 2, IDF1 = 2 / 4 = 0.5.
  Evaluator ev(test_classes(), opts());
  const auto gt = row({1001, 1001, 1001, 1001, R, R});
  for (int t = 0; t < 4; ++t) {
    const int id = t < 2 ? 1005 : 1007;
    ev.add_frame("s", t, gt, row({id, id, id, id, R, R}));
  }
  const Results r = ev.finish();
  const auto& car = r.classes[1];
  CHECK(car.tracking.deta == Approx(1.0));
  CHECK(car.tracking.assa == Approx(0.5));
  CHECK(car.tracking.hota == Approx(std::sqrt(0.5)));
  CHECK(car.tracking.loca == Approx(1.0));
  CHECK(car.hota_stats.idtp == 2);
  CHECK(car.hota_stats.idfn == 2);
  CHECK(car.hota_stats.idfp == 2);
  CHECK(car.tracking.idf1 == Approx(0.5));
  CHECK(car.tracking.idr == Approx(0.5));
  CHECK(car.tracking.idp == Approx(0.5));
  CHECK(r.tracking_classes == 1);  // van has no detection: left out of the class mean
  CHECK(r.tracking.hota == Approx(std::sqrt(0.5)));
  CHECK(r.classes[0].tracking.hota == 0);  // stuff: no HOTA
}

TEST_CASE("eval: HOTA and IDF1 with a fragmented track and an FP on void") {
  // Id 5 on frames 0, 1 and 3; nothing on frame 2. Frame 0 also has id 9 lying wholly on GT void:
  // it is left out (not an FP), as TrackEval drops unmatched detections in ignore regions.
  // gt count 4, pred count 3; TP 3, FN 1: DetA 3/4. AssA = 3 * 3/(4+3-3) / 3 = 0.75. HOTA 0.75.
  // IDF1: IDTP 3, IDFN 1, IDFP 0: 3 / (3 + 0.5) = 6/7.
  Evaluator ev(test_classes(), opts());
  const auto gt = row({1001, 1001, 1001, 1001, V, V});
  ev.add_frame("s", 0, gt, row({1005, 1005, 1005, 1005, 1009, 1009}));
  ev.add_frame("s", 1, gt, row({1005, 1005, 1005, 1005, R, R}));
  ev.add_frame("s", 2, gt, row({R, R, R, R, R, R}));
  ev.add_frame("s", 3, gt, row({1005, 1005, 1005, 1005, R, R}));
  const Results r = ev.finish();
  const auto& car = r.classes[1];
  CHECK(car.hota_stats.tp[0] == 3);
  CHECK(car.hota_stats.fn[0] == 1);
  CHECK(car.hota_stats.fp[0] == 0);
  CHECK(car.tracking.deta == Approx(0.75));
  CHECK(car.tracking.assa == Approx(0.75));
  CHECK(car.tracking.hota == Approx(0.75));
  CHECK(car.tracking.idf1 == Approx(6.0 / 7.0));
  CHECK(car.hota_stats.idfp == 0);
}

TEST_CASE("eval: HOTA counts a match only at the alphas its IoU reaches, LocA averages them") {
  // One frame: GT car 8 pixels, predicted car on 5 of them: IoU 5/8 = 0.625, matched for alpha
  // 0.05 .. 0.60 (12 of 19), unmatched (FN + FP) for 0.65 .. 0.95. HOTA, DetA and AssA are 1 at
  // the 12 and 0 at the 7: 12/19. LocA is 0.625 at the 12 and TrackEval's 1 at TP 0:
  // (12 * 0.625 + 7) / 19. IDF1 1 (IoU >= 0.5).
  Evaluator ev(test_classes(), opts());
  ev.add_frame("s", 0, row({1001, 1001, 1001, 1001, 1001, 1001, 1001, 1001}),
               row({1003, 1003, 1003, 1003, 1003, R, R, R}));
  const Results r = ev.finish();
  const auto& t = r.classes[1].tracking;
  CHECK(r.classes[1].hota_stats.tp[11] == 1);
  CHECK(r.classes[1].hota_stats.tp[12] == 0);
  CHECK(t.hota == Approx(12.0 / 19));
  CHECK(t.deta == Approx(12.0 / 19));
  CHECK(t.assa == Approx(12.0 / 19));
  CHECK(t.loca == Approx((12 * 0.625 + 7) / 19));
  CHECK(t.idf1 == Approx(1.0));
}

TEST_CASE("eval: HOTA and IDF1 combine sequences as TrackEval does") {
  // The two sequences above in one run: TP 4 + 3, FN 0 + 1: DetA 7/8; AssA weighted by TP:
  // (0.5 * 4 + 0.75 * 3) / 7; HOTA = sqrt(DetA * AssA). IDF1 from the summed counts: IDTP 2 + 3,
  // IDFN 2 + 1, IDFP 2 + 0: 5 / (5 + 1 + 1.5).
  Evaluator ev(test_classes(), opts());
  const auto gt = row({1001, 1001, 1001, 1001, R, R});
  for (int t = 0; t < 4; ++t) {
    const int id = t < 2 ? 1005 : 1007;
    ev.add_frame("a", t, gt, row({id, id, id, id, R, R}));
  }
  ev.add_frame("b", 0, gt, row({1005, 1005, 1005, 1005, R, R}));
  ev.add_frame("b", 1, gt, row({1005, 1005, 1005, 1005, R, R}));
  ev.add_frame("b", 2, gt, row({R, R, R, R, R, R}));
  ev.add_frame("b", 3, gt, row({1005, 1005, 1005, 1005, R, R}));
  const Results r = ev.finish();
  const auto& t = r.classes[1].tracking;
  const double assa = (0.5 * 4 + 0.75 * 3) / 7;
  CHECK(t.deta == Approx(7.0 / 8));
  CHECK(t.assa == Approx(assa));
  CHECK(t.hota == Approx(std::sqrt(7.0 / 8 * assa)));
  CHECK(t.idf1 == Approx(5.0 / 7.5));
}

TEST_CASE("eval: HOTA with two tracks and one partial match") {
  // Two GT cars A (pixels 0-3) and B (4-7) over 3 frames, followed by ids 5 and 6; in frame 2 id 5
  // covers 3 of A's 4 pixels (IoU 3/4). TP 6 up to alpha 0.70, 5 from 0.80 on (A missed in frame 2:
  // one FN and one FP there). IDF1 1: both IoUs are >= 0.5 in every frame.
  Evaluator ev(test_classes(), opts());
  const auto gt = row({1001, 1001, 1001, 1001, 1002, 1002, 1002, 1002});
  ev.add_frame("s", 0, gt, row({1005, 1005, 1005, 1005, 1006, 1006, 1006, 1006}));
  ev.add_frame("s", 1, gt, row({1005, 1005, 1005, 1005, 1006, 1006, 1006, 1006}));
  ev.add_frame("s", 2, gt, row({1005, 1005, 1005, R, 1006, 1006, 1006, 1006}));
  const Results r = ev.finish();
  const auto& s = r.classes[1].hota_stats;
  CHECK(s.tp[0] == 6);
  CHECK(s.tp[13] == 6);  // alpha 0.70
  CHECK(s.tp[15] == 5);  // alpha 0.80
  CHECK(s.fn[15] == 1);
  CHECK(s.fp[15] == 1);
  CHECK(r.classes[1].tracking.idf1 == Approx(1.0));
}

TEST_CASE("eval: --mots-rules kitti keeps a prediction's void pixels in the IoU union") {
  // Frame 0: GT car on pixels 0-3, pixels 4-5 void; the predicted car covers 0-5. MOPT: IoU
  // 4 / (6 - 2 + 4 - 4) = 1. KITTI-MOTS (TrackEval): 4 / (4 + 6 - 4) = 2/3.
  // Frame 1: the prediction covers pixel 3 and the void pixels: IoU 1/6 (KITTI) or 1/4 (MOPT),
  // unmatched, and 2 of its 3 pixels are void: removed / not an FP under both rules; the GT is FN.
  // TP 1, FN 1, FP 0: MOTSA 1/2 both; sMOTSA 2/3 / 2 (KITTI) or 1/2 (MOPT); MOTSP 2/3 or 1.
  const auto gt = row({1001, 1001, 1001, 1001, V, V});
  const auto p0 = row({1005, 1005, 1005, 1005, 1005, 1005});
  const auto p1 = row({R, R, R, 1006, 1006, 1006});
  Options kitti = opts();
  kitti.mots_rules = MotsRules::kKitti;
  Evaluator ek(test_classes(), kitti), em(test_classes(), opts());
  for (Evaluator* ev : {&ek, &em}) {
    ev->add_frame("s", 0, gt, p0);
    ev->add_frame("s", 1, gt, p1);
  }
  const Results rk = ek.finish(), rm = em.finish();
  const auto &k = rk.classes[1], &m = rm.classes[1];
  CHECK(k.mots_stats.tp == 1);
  CHECK(k.mots_stats.fn == 1);
  CHECK(k.mots_stats.fp == 0);
  CHECK(k.motsa == Approx(0.5));
  CHECK(k.smotsa == Approx(1.0 / 3));
  CHECK(k.motsp == Approx(2.0 / 3));
  CHECK(m.motsa == Approx(0.5));
  CHECK(m.smotsa == Approx(0.5));
  CHECK(m.motsp == Approx(1.0));
  // The PQ family keeps MOPT's rules under both.
  CHECK(k.pq == Approx(m.pq));
  // HOTA follows the MOTS rules: the frame-0 match holds up to alpha 0.65 with IoU 2/3 (KITTI) and
  // at every alpha with IoU 1 (MOPT).
  CHECK(k.hota_stats.tp[12] == 1);
  CHECK(k.hota_stats.tp[13] == 0);
  CHECK(m.hota_stats.tp[18] == 1);
  CHECK(k.hota_stats.fp[0] == 0);
}

TEST_CASE("eval: --mots-rules kitti counts an ID switch across a gap, as TrackEval's CLEAR") {
  // GT car over 3 frames, exactly predicted by id 5, missing in frame 1, then id 7: one IDSW.
  Options kitti = opts();
  kitti.mots_rules = MotsRules::kKitti;
  Evaluator ev(test_classes(), kitti);
  const auto gt = row({1001, 1001, 1001, 1001, R, R});
  ev.add_frame("s", 0, gt, row({1005, 1005, 1005, 1005, R, R}));
  ev.add_frame("s", 1, gt, row({R, R, R, R, R, R}));
  ev.add_frame("s", 2, gt, row({1007, 1007, 1007, 1007, R, R}));
  const Results r = ev.finish();
  const auto& car = r.classes[1];
  CHECK(car.mots_stats.tp == 2);
  CHECK(car.mots_stats.fn == 1);
  CHECK(car.mots_stats.ids == 1);
  CHECK(car.motsa == Approx((2.0 - 0 - 1) / 3));
}
