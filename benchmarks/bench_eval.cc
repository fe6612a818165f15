// Speed of `mopt eval`'s work: 1000 generated 1242x375 frames through the Evaluator (pixel
// counting, matching, IDS, STQ and VPQ bookkeeping, finish), and the PNG decoding that the CLI adds
// per frame.
#include <benchmark/benchmark.h>
#include <omp.h>

#include <algorithm>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "datasets/readers.h"
#include "eval/metrics.h"

using namespace mopt::eval;
using namespace mopt::datasets;

namespace {

constexpr int kW = 1242, kH = 375;

// A street-like frame: sky, buildings, road and vegetation bands, and 8 cars/vans moving with `t`.
// The prediction is shifted by 2 px, and every 7th frame gives car 3 another id.
void make_frame(int t, bool pred, mopt::PanopticFrame& f) {
  f.class_map.create(kH, kW, CV_8UC1);
  f.track_map.create(kH, kW, CV_32SC1);
  const int s = pred ? 2 : 0;
  f.class_map.setTo(5);                                           // Road
  f.class_map(cv::Rect(0, 0, kW, 120 + s)).setTo(1);              // Sky
  f.class_map(cv::Rect(0, 120 + s, 400, 100)).setTo(4);           // Building
  f.class_map(cv::Rect(800, 120 + s, 442, 90)).setTo(2);          // Tree
  f.class_map(cv::Rect(0, 220 + s, kW, 15)).setTo(6);             // GuardRail
  if (!pred) f.class_map(cv::Rect(600, 300, 40, 20)).setTo(255);  // void
  f.track_map.setTo(0);
  for (int k = 0; k < 8; ++k) {
    const int x = (60 + k * 150 + t * (k + 1)) % (kW - 120) + s;
    const cv::Rect box(x, 230 + (k % 3) * 30, 100 - k * 5, 50 + k * 3);
    const int cls = k % 4 == 3 ? 13 : 12;  // Van or Car
    int id = k + 1;
    if (pred && k == 3 && (t / 7) % 2 == 1) id = 100 + k;
    f.class_map(box).setTo(cls);
    f.track_map(box).setTo(id);
  }
}

// 1000 frames held in memory would take 4.6 GB: 50 are generated and cycled in time order.
void make_frames(std::vector<mopt::PanopticFrame>& gt, std::vector<mopt::PanopticFrame>& pred) {
  gt.assign(50, {});
  pred.assign(50, {});
  for (int i = 0; i < 50; ++i) {
    make_frame(i, false, gt[i]);
    make_frame(i, true, pred[i]);
  }
}

void BM_Evaluate1000Frames(benchmark::State& state) {
  omp_set_num_threads(static_cast<int>(state.range(0)));
  const ClassSet cs = ClassSet::builtin("vkitti2");
  std::vector<mopt::PanopticFrame> gt, pred;
  make_frames(gt, pred);
  for (auto _ : state) {
    Evaluator ev(cs);
    for (int f = 0; f < 1000; ++f) ev.add_frame("Scene01/clone", f, gt[f % 50], pred[f % 50]);
    Results r = ev.finish();
    benchmark::DoNotOptimize(r.all.sptq);
  }
  state.SetItemsProcessed(state.iterations() * 1000);
  state.counters["frames_per_s"] =
      benchmark::Counter(1000.0 * state.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_Evaluate1000Frames)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

// As `mopt eval` runs it: frames counted in parallel in batches of 32 (one frame per thread), then
// added in order. There is no barrier inside a frame, which matters when the cores are shared.
void BM_Evaluate1000FramesBatched(benchmark::State& state) {
  const int threads = static_cast<int>(state.range(0));
  omp_set_num_threads(threads);
  const ClassSet cs = ClassSet::builtin("vkitti2");
  std::vector<mopt::PanopticFrame> gt, pred;
  make_frames(gt, pred);
  for (auto _ : state) {
    Evaluator ev(cs);
    for (int begin = 0; begin < 1000; begin += 32) {
      const int end = std::min(1000, begin + 32);
      std::vector<std::vector<PairCount>> counted(end - begin);
#pragma omp parallel for schedule(dynamic, 1)
      for (int f = begin; f < end; ++f)
        counted[f - begin] = count_pairs(gt[f % 50], pred[f % 50], cs, "bench");
      for (int f = begin; f < end; ++f)
        ev.add_pairs("Scene01/clone", f, std::move(counted[f - begin]));
    }
    Results r = ev.finish();
    benchmark::DoNotOptimize(r.all.sptq);
  }
  state.SetItemsProcessed(state.iterations() * 1000);
  state.counters["frames_per_s"] =
      benchmark::Counter(1000.0 * state.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_Evaluate1000FramesBatched)
    ->Arg(1)
    ->Arg(2)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// Decoding one GT frame (VKITTI2 class RGB + instance PNG) and one mopt prediction PNG.
void BM_DecodeFramePngs(benchmark::State& state) {
  omp_set_num_threads(1);
  const ClassSet cs = ClassSet::builtin("vkitti2");
  const auto dir = std::filesystem::temp_directory_path() / "mopt_bench_eval";
  std::filesystem::create_directories(dir);
  mopt::PanopticFrame g, p;
  make_frame(3, false, g);
  make_frame(3, true, p);
  cv::Mat rgb(kH, kW, CV_8UC3), inst(kH, kW, CV_8UC1), lab(kH, kW, CV_16UC1);
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x) {
      const int c = g.class_map.at<uint8_t>(y, x);
      const auto col = c == 255 ? std::array<uint8_t, 3>{0, 0, 0} : cs[c].rgb;
      rgb.at<cv::Vec3b>(y, x) = {col[2], col[1], col[0]};
      inst.at<uint8_t>(y, x) = static_cast<uint8_t>(g.track_map.at<int32_t>(y, x));
      const int pc = p.class_map.at<uint8_t>(y, x);
      lab.at<uint16_t>(y, x) =
          pc == 255 ? 65535 : static_cast<uint16_t>(pc * 1000 + p.track_map.at<int32_t>(y, x));
    }
  const std::string cpath = (dir / "classgt_00000.png").string();
  const std::string ipath = (dir / "instancegt_00000.png").string();
  const std::string ppath = (dir / "000000.png").string();
  cv::imwrite(cpath, rgb);
  cv::imwrite(ipath, inst);
  cv::imwrite(ppath, lab);
  const ColorMap colors = colors_from_classes(cs);
  for (auto _ : state) {
    auto gf = read_vkitti2(cpath, ipath, colors, cs);
    auto pf = read_mopt_png(ppath);
    benchmark::DoNotOptimize(gf.class_map.data);
    benchmark::DoNotOptimize(pf.class_map.data);
  }
  state.SetItemsProcessed(state.iterations());
  std::filesystem::remove_all(dir);
}
BENCHMARK(BM_DecodeFramePngs)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
