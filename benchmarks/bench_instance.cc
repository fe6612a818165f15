// Instance and tracking head ops at PanopticTrackNet B5 sizes for a 384x1248 input: RPN levels
// P4..P32 = 96x312, 48x156, 24x78, 12x39 (3 anchors), 256-channel FPN features, 1000 proposals, 100
// detections. Fast kernels at the default ISA (MOPT_ISA caps it); the argument is the thread count.
//   build-*/benchmarks/bench_instance [--benchmark_filter=RoIAlign]
#include <benchmark/benchmark.h>

#include <cstdint>
#include <random>
#include <vector>

#include "core/graph/attributes.h"
#include "kernels/cpu/anchor_proposals.h"
#include "kernels/cpu/class_slice.h"
#include "kernels/cpu/detection_output.h"
#include "kernels/cpu/mask_pool.h"
#include "kernels/cpu/mask_select.h"
#include "kernels/cpu/multi_level_roi_align.h"
#include "kernels/isa.h"

using namespace mopt;

namespace {

const int kLevelH[4] = {96, 48, 24, 12}, kLevelW[4] = {312, 156, 78, 39};
constexpr int kC = 256, kImageH = 384, kImageW = 1248;

std::vector<float> uniform(size_t n, uint32_t seed, float lo, float hi) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> d(lo, hi);
  std::vector<float> v(n);
  for (auto& x : v) x = d(rng);
  return v;
}

std::vector<float> random_boxes(int n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> x(0, kImageW - 1), y(0, kImageH - 1), s(8, 300);
  std::vector<float> b;
  for (int i = 0; i < n; ++i) {
    const float x1 = x(rng), y1 = y(rng);
    b.insert(b.end(), {x1, y1, std::min<float>(x1 + s(rng), kImageW),
                       std::min<float>(y1 + s(rng), kImageH)});
  }
  return b;
}

void BM_AnchorProposals(benchmark::State& state) {
  AnchorProposalsAttrs a;
  a.strides = {4, 8, 16, 32};
  a.anchor_sizes = {32, 64, 128, 256};
  a.ratios = {0.5f, 1.f, 2.f};
  a.image_h = 375;
  a.image_w = 1242;
  std::vector<std::pair<int, int>> hw;
  std::vector<std::vector<float>> obj, del;
  const float* po[4];
  const float* pd[4];
  for (int l = 0; l < 4; ++l) {
    hw.emplace_back(kLevelH[l], kLevelW[l]);
    obj.push_back(uniform(size_t(kLevelH[l]) * kLevelW[l] * 3, 1 + l, -8, 8));
    del.push_back(uniform(size_t(kLevelH[l]) * kLevelW[l] * 12, 11 + l, -0.5, 0.5));
    po[l] = obj[l].data();
    pd[l] = del[l].data();
  }
  kernels::cpu::AnchorProposals k(a, hw);
  std::vector<char> scratch(k.scratch_bytes() + 64);
  std::vector<float> boxes(4000), scores(1000);
  int count = 0;
  for (auto _ : state) {
    count = k.run(po, pd, 4, boxes.data(), scores.data(), scratch.data(),
                  static_cast<int>(state.range(0)));
    benchmark::DoNotOptimize(boxes.data());
  }
  state.counters["proposals"] = count;
}

void roi_align_bench(benchmark::State& state, int R, int out) {
  MultiLevelRoIAlignAttrs a;
  a.strides = {4, 8, 16, 32};
  a.output_h = a.output_w = out;
  std::vector<std::vector<float>> feats;
  kernels::reference::RoIFeatureLevel levels[4];
  for (int l = 0; l < 4; ++l) {
    feats.push_back(uniform(size_t(kLevelH[l]) * kLevelW[l] * kC, 21 + l, -1, 1));
    levels[l] = {kLevelH[l], kLevelW[l], feats[l].data()};
  }
  const auto boxes = random_boxes(R, 5);
  std::vector<float> output(size_t(R) * out * out * kC);
  for (auto _ : state) {
    kernels::cpu::multi_level_roi_align(kernels::default_isa(), a, levels, 4, kC, boxes.data(), R,
                                        output.data(), static_cast<int>(state.range(0)));
    benchmark::DoNotOptimize(output.data());
  }
}
void BM_RoIAlign_Box_1000x7x7(benchmark::State& state) { roi_align_bench(state, 1000, 7); }
void BM_RoIAlign_Mask_100x14x14(benchmark::State& state) { roi_align_bench(state, 100, 14); }

void BM_DetectionOutput(benchmark::State& state) {
  DetectionOutputAttrs a;
  a.num_classes = 4;
  a.image_h = 375;
  a.image_w = 1242;
  a.score_threshold = 0.05f;  // low threshold: many candidates, the NMS-heavy case
  const int R = 1000;
  const auto props = random_boxes(R, 7);
  const auto logits = uniform(size_t(R) * 4, 8, -3, 3);
  const auto deltas = uniform(size_t(R) * 16, 9, -1, 1);
  kernels::cpu::DetectionOutput k(a, R);
  std::vector<char> scratch(k.scratch_bytes() + 64);
  std::vector<float> boxes(400), scores(100);
  std::vector<int32_t> classes(100);
  for (auto _ : state) {
    k.run(props.data(), logits.data(), deltas.data(), R, boxes.data(), scores.data(),
          classes.data(), scratch.data(), static_cast<int>(state.range(0)));
    benchmark::DoNotOptimize(boxes.data());
  }
}

void BM_MaskSelect(benchmark::State& state) {
  const int D = 100, K = 4;
  const auto x = uniform(size_t(D) * 784 * K, 3, -4, 4);
  std::vector<int32_t> cls(D);
  for (int d = 0; d < D; ++d) cls[d] = d % 3;
  std::vector<float> out(size_t(D) * 784);
  for (auto _ : state) {
    kernels::cpu::mask_select(x.data(), cls.data(), D, 784, K, out.data(),
                              static_cast<int>(state.range(0)));
    benchmark::DoNotOptimize(out.data());
  }
}

void BM_MaskPool(benchmark::State& state) {
  const int D = 100;
  const auto mask = uniform(size_t(D) * 784, 4, -6, 6);
  const auto feat = uniform(size_t(D) * 196 * kC, 5, -1, 1);
  std::vector<float> out(size_t(D) * kC);
  for (auto _ : state) {
    kernels::cpu::mask_pool(mask.data(), feat.data(), D, 14, 14, kC, 1e-6f, out.data(),
                            static_cast<int>(state.range(0)));
    benchmark::DoNotOptimize(out.data());
  }
}

void BM_ClassSlice(benchmark::State& state) {
  const int D = 100;
  const auto x = uniform(size_t(D) * 96, 6, -1, 1);
  std::vector<int32_t> cls(D);
  for (int d = 0; d < D; ++d) cls[d] = d % 3;
  std::vector<float> out(size_t(D) * 32);
  for (auto _ : state) {
    kernels::cpu::class_slice(x.data(), cls.data(), D, 32, 3, out.data(),
                              static_cast<int>(state.range(0)));
    benchmark::DoNotOptimize(out.data());
  }
}

}  // namespace

BENCHMARK(BM_AnchorProposals)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_RoIAlign_Box_1000x7x7)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_RoIAlign_Mask_100x14x14)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_DetectionOutput)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_MaskSelect)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_MaskPool)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_ClassSlice)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_MAIN();
