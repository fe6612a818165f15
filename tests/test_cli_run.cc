// End to end: export the tiny graph (python exporter; the committed fixture if python/torch are
// missing), write a few synthetic frames, run `mopt run`, and check that the files read back and
// agree with the Pipeline's in-memory frames. Then the error cases of `mopt run`.
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>
#include <sstream>

#include "command_util.h"
#include "exported_graphs.h"
#include "eval/readers.h"
#include "graph_builder.h"
#include "mopt/pipeline.h"

namespace fs = std::filesystem;
using namespace mopt;

namespace {

const fs::path kWork = fs::path(MOPT_BINARY_DIR) / "test-data" / "cli_run";

using Result = mopt::test::CommandResult;
using mopt::test::tiny_graph;

Result sh(const std::string& cmd) {
  // One log per process: ctest runs the cases of this program in parallel.
  return mopt::test::run_command(cmd,
                                 kWork / ("last_command." + std::to_string(::getpid()) + ".log"));
}

std::string q(const fs::path& p) { return mopt::test::quote(p); }


nlohmann::json read_json(const fs::path& p) {
  std::ifstream in(p);
  return nlohmann::json::parse(in);
}

}  // namespace

TEST_CASE("mopt run on a synthetic scene: files agree with the Pipeline's frames") {
  const std::string graph = tiny_graph();
  const fs::path ds = kWork / "e2e_ds", out = kWork / "e2e_out";
  fs::remove_all(ds);
  fs::remove_all(out);
  REQUIRE(sh(std::string(MOPT_CLI) + " synth --out " + q(ds) +
             " --frames 4 --size 128x64 --png --seed 3")
              .code == 0);
  const fs::path scene = ds / "Scene01" / "clone";
  const Result r =
      sh(std::string(MOPT_CLI) + " run " + q(graph) + " --input " + q(scene) + " --output " +
         q(out) + " --format all --video " + q(out / "run.avi") + " --threads 2 --progress lines");
  INFO(r.out);
  REQUIRE(r.code == 0);
  CHECK_THAT(r.out, Catch::Contains("4 frames (0 skipped)") && Catch::Contains("network") &&
                        Catch::Contains("post-ops"));

  // The same frames in memory.
  auto model = Model::load(graph);
  PipelineOptions po;
  po.size_policy = SizePolicy::Resize;
  Pipeline p(model, po);
  std::vector<std::string> names;
  for (const auto& c : model->info().classes) names.push_back(c.name);
  const eval::KittiMotsTxt txt((out / "kitti-mots" / "Scene01_clone.txt").string());
  int things_seen = 0;
  for (int i = 0; i < 4; ++i) {
    char rgb[32], stem[32];
    std::snprintf(rgb, sizeof(rgb), "rgb_%05d.png", i);
    std::snprintf(stem, sizeof(stem), "%06d", i);
    const cv::Mat img = cv::imread((scene / "frames" / "rgb" / "Camera_0" / rgb).string());
    const PanopticFrame mem = p.step(img);

    const PanopticFrame disk = eval::read_mopt_png((out / (std::string(stem) + ".png")).string());
    REQUIRE(disk.class_map.size() == img.size());
    CHECK(cv::countNonZero(disk.class_map != mem.class_map) == 0);
    CHECK(cv::countNonZero(disk.track_map != mem.track_map) == 0);

    const auto j = read_json(out / "segments" / (std::string(stem) + ".json"));
    CHECK(j["frame"] == i);
    REQUIRE(j["segments"].size() == mem.segments.size());
    for (size_t k = 0; k < mem.segments.size(); ++k) {
      const Segment& s = mem.segments[k];
      const auto& js = j["segments"][k];
      CHECK(js["class_id"] == s.class_id);
      CHECK(js["class"] == names[s.class_id]);
      CHECK(js["track_id"] == s.track_id);
      CHECK(js["area"] == s.area);
      CHECK(js["score"].get<double>() == Approx(s.score));
      CHECK(js["box"][2].get<double>() == Approx(s.box.x + s.box.width));
      things_seen += s.is_thing && s.area > 0;
    }

    // KITTI-MOTS PNG and txt: the thing pixels, with class Car = 1, Truck = 3, Van = 4.
    const PanopticFrame kpng = eval::read_kitti_mots_png(
        (out / "kitti-mots" / "Scene01_clone" / (std::string(stem) + ".png")).string());
    const PanopticFrame ktxt = txt.frame(i, img.rows, img.cols);
    for (const PanopticFrame* k : {&kpng, &ktxt}) {
      // Readers give track = instance + 1 and class = KITTI-MOTS class (0 background).
      cv::Mat mem_things = mem.track_map > 0, k_things = k->track_map > 0;
      CHECK(cv::countNonZero(mem_things != k_things) == 0);
    }
    CHECK(cv::countNonZero(kpng.track_map != ktxt.track_map) == 0);

    // Overlays are JPEG by default.
    const cv::Mat overlay = cv::imread((out / "overlay" / (std::string(stem) + ".jpg")).string());
    CHECK(overlay.size() == img.size());
  }
  CHECK(things_seen > 0);
  cv::VideoCapture v((out / "run.avi").string());
  REQUIRE(v.isOpened());
  cv::Mat vf;
  int nv = 0;
  while (v.read(vf)) ++nv;
  CHECK(nv == 4);
  // No temporary file is left behind.
  for (const auto& e : fs::recursive_directory_iterator(out))
    CHECK(e.path().string().find(".tmp") == std::string::npos);

  // mopt eval pairs the prediction folder with the scene by frame number.
  const Result ev = sh(std::string(MOPT_CLI) + " eval --gt " + q(scene) + " --pred " + q(out) +
                       " --no-per-class --json " + q(kWork / "e2e_eval.json"));
  INFO(ev.out);
  CHECK(ev.code == 0);
  const auto ej = read_json(kWork / "e2e_eval.json");
  CHECK(ej.dump().find("\"missing_predictions\":\"0\"") != std::string::npos);
}

TEST_CASE("mopt run: an image folder, --on-error stop and skip, --max-frames") {
  const std::string graph = tiny_graph();
  const fs::path in = kWork / "folder_in", out = kWork / "folder_out";
  fs::remove_all(in);
  fs::remove_all(out);
  fs::create_directories(in);
  for (int i : {1, 2, 10})
    cv::imwrite((in / ("f" + std::to_string(i) + ".png")).string(),
                cv::Mat(64, 128, CV_8UC3, cv::Scalar(20 * i, 90, 160)));
  std::ofstream(in / "f5.png") << "broken";
  const std::string base = std::string(MOPT_CLI) + " run " + q(graph) + " --input " + q(in) +
                           " --output " + q(out) + " --progress none";
  Result r = sh(base);
  CHECK(r.code == 1);
  CHECK_THAT(r.out, Catch::Contains("mopt: error:") && Catch::Contains("f5.png") &&
                        Catch::Contains("--on-error skip"));
  // Natural order: f1, f2 were done before f5 stopped the run; f10 was not. Outputs are named
  // after their source.
  CHECK(fs::exists(out / "f1.png"));
  CHECK(fs::exists(out / "f2.png"));
  CHECK_FALSE(fs::exists(out / "f10.png"));
  r = sh(base + " --on-error skip --overwrite");
  INFO(r.out);
  CHECK(r.code == 0);
  CHECK_THAT(r.out, Catch::Contains("warning") && Catch::Contains("f5.png") &&
                        Catch::Contains("3 frames (1 skipped)"));
  CHECK(fs::exists(out / "f10.png"));
  r = sh(
      base +
      " --on-error skip --max-frames 2 --no-overlay --no-segments --tracker mask-iou --overwrite");
  CHECK(r.code == 0);
  CHECK_THAT(r.out, Catch::Contains("2 frames (0 skipped)"));
}

TEST_CASE("mopt run: errors before any work, and a LiDAR graph on camera images") {
  const fs::path in = kWork / "err_in";
  fs::remove_all(in);
  fs::create_directories(in);
  cv::imwrite((in / "a.png").string(), cv::Mat(64, 128, CV_8UC3, cv::Scalar(1, 2, 3)));
  std::ofstream(kWork / "a_file") << "x";
  // The output folder is checked before the model is even opened (this model does not exist).
  Result r = sh(std::string(MOPT_CLI) + " run " + q(kWork / "missing.mopt") + " --input " + q(in) +
                " --output " + q(kWork / "a_file" / "out"));
  CHECK(r.code == 1);
  CHECK_THAT(r.out, Catch::Contains("cannot create the output folder"));
  fs::remove_all(kWork / "err_out");
  r = sh(std::string(MOPT_CLI) + " run " + q(tiny_graph()) + " --input " + q(kWork / "nothing") +
         " --output " + q(kWork / "err_out"));
  CHECK(r.code == 1);
  CHECK_THAT(r.out, Catch::Contains("nothing: no such file or folder"));
  CHECK_FALSE(fs::exists(kWork / "err_out"));  // a failed run leaves no empty folder behind
  r = sh(std::string(MOPT_CLI) + " run " + q(tiny_graph()) + " --input " + q(in) + " --output " +
         q(kWork / "err_out") + " --size-mismatch error");
  if (tiny_graph().find("fixtures") == std::string::npos) {
    CHECK(r.code == 0);  // 128x64 frames fit the 64x128 graph
  } else {
    CHECK_THAT(r.out, Catch::Contains("not the model's input size"));
  }
  r = sh(std::string(MOPT_CLI) + " run " + q(tiny_graph()) + " --input " + q(in) + " --output " +
         q(kWork / "err_out") + " --overwrite --video " + q(kWork / "x.mkv"));
  CHECK_THAT(r.out, Catch::Contains("x.mkv") && Catch::Contains(".avi"));

  // A 5-channel LiDAR graph.
  test::GraphBuilder b;
  const int x = b.input("image", {1, 64, 128, 5});
  b.output(b.node("relu", ReluAttrs{}, {x}));
  b.graph.info.modality = Modality::Lidar;
  b.graph.info.inputs[0].channel_order = ChannelOrder::Lidar5;
  const auto bytes = b.bytes();
  const fs::path lidar = kWork / "lidar.mopt";
  std::ofstream(lidar, std::ios::binary)
      .write(reinterpret_cast<const char*>(bytes.data()),
             static_cast<std::streamsize>(bytes.size()));
  r = sh(std::string(MOPT_CLI) + " run " + q(lidar) + " --input " + q(in) + " --output " +
         q(kWork / "err_out") + " --overwrite");
  CHECK(r.code == 1);
  CHECK_THAT(r.out, Catch::Contains("LiDAR graph") && Catch::Contains("cannot take"));
}
