// The C++ side of bench_step.py: Pipeline::step per-frame wall time on RGB frames, measured the
// way the Python side measures mopt.Pipeline.step (same frames, same raw-buffer step, same loop).
// Usage: mopt_bench_step MODEL REPEATS THREADS IMAGE...   prints one line per repeat: the
// mean ms of a step, and the mean of its preprocess + network + post-ops timings.
#include <malloc.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "mopt/mopt.h"

int main(int argc, char** argv) {
  if (argc < 5) {
    std::fprintf(stderr, "usage: %s MODEL REPEATS THREADS IMAGE...\n", argv[0]);
    return 2;
  }
  // MOPT_BENCH_MALLOPT=1: the glibc settings the Python module makes at import (module.cc).
  const char* same = std::getenv("MOPT_BENCH_MALLOPT");
  if (same && same[0] == '1') {
    mallopt(M_MMAP_THRESHOLD, 32 << 20);
    mallopt(M_TRIM_THRESHOLD, 128 << 20);
  }
  try {
    const int repeats = std::atoi(argv[2]);
    mopt::PipelineOptions o;
    o.num_threads = std::atoi(argv[3]);
    o.size_policy = mopt::SizePolicy::Letterbox;
    mopt::Pipeline pipeline(mopt::Model::load(argv[1]), o);
    std::vector<cv::Mat> frames;
    for (int i = 4; i < argc; ++i) {
      cv::Mat bgr = cv::imread(argv[i], cv::IMREAD_COLOR), rgb;
      if (bgr.empty()) throw mopt::Error(std::string(argv[i]) + ": cannot read the image");
      cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
      frames.push_back(rgb);
    }
    pipeline.step(frames[0].data, frames[0].rows, frames[0].cols, mopt::ChannelOrder::RGB);
    for (int r = 0; r < repeats; ++r) {
      pipeline.reset();
      double total = 0, inside = 0;
      for (const cv::Mat& f : frames) {
        const auto t0 = std::chrono::steady_clock::now();
        const mopt::PanopticFrame out =
            pipeline.step(f.data, f.rows, f.cols, mopt::ChannelOrder::RGB, f.step[0]);
        total += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0)
                     .count();
        const mopt::StepTimings& t = pipeline.last_timings();
        inside += t.preprocess_ms + t.network_ms + t.postops_ms;
      }
      const double n = static_cast<double>(frames.size());
      std::printf("%.4f %.4f\n", total / n, inside / n);
      std::fflush(stdout);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "mopt_bench_step: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
