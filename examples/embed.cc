// Embedding mopt: load a graph, run a sequence of images, print the segments of each frame.
// Usage: mopt_embed MODEL.mopt IMAGE...
#include <cstdio>
#include <opencv2/imgcodecs.hpp>

#include "mopt/mopt.h"

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s MODEL.mopt IMAGE...\n", argv[0]);
    return 2;
  }
  try {
    mopt::PipelineOptions options;
    options.size_policy = mopt::SizePolicy::Letterbox;  // any image size, aspect kept
    mopt::Pipeline pipeline(mopt::Model::load(argv[1]), options);
    for (int i = 2; i < argc; ++i) {
      const cv::Mat bgr = cv::imread(argv[i]);
      if (bgr.empty()) throw mopt::Error(std::string(argv[i]) + ": cannot read the image");
      const mopt::PanopticFrame frame = pipeline.step(bgr);
      const auto& names = pipeline.model().info().classes;
      std::printf("%s: %zu segments, network %.1f ms, post-ops %.1f ms\n", argv[i],
                  frame.segments.size(), pipeline.last_timings().network_ms,
                  pipeline.last_timings().postops_ms);
      for (const mopt::Segment& s : frame.segments)
        if (s.area > 0)
          std::printf("  %-12s track %3d  score %.2f  area %lld\n", names[s.class_id].name.c_str(),
                      s.track_id, s.score, static_cast<long long>(s.area));
    }
  } catch (const mopt::Error& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
  return 0;
}
