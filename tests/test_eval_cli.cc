// End-to-end test of `mopt eval` on generated Virtual KITTI 2 ground truth and mopt label PNGs.
#include <sys/wait.h>

#include <catch2/catch.hpp>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "eval/rle.h"

namespace fs = std::filesystem;

namespace {

struct RunResult {
  int code;
  std::string output;
};

RunResult run(const std::string& args) {
  const std::string cmd = std::string(MOPT_CLI) + " eval " + args + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  REQUIRE(p != nullptr);
  std::string out;
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof(buf), p)) > 0) out.append(buf, n);
  const int status = pclose(p);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}

// 20x10 frame: Road everywhere, a Car (class 12) box at columns 5..9, rows 2..6; Sky in row 0.
void write_gt(const fs::path& var, int frame) {
  char name[64];
  const fs::path cdir = var / "frames/classSegmentation/Camera_0";
  const fs::path idir = var / "frames/instanceSegmentation/Camera_0";
  fs::create_directories(cdir);
  fs::create_directories(idir);
  cv::Mat cls(10, 20, CV_8UC3, cv::Scalar(100, 60, 100));  // BGR of Road (100,60,100)
  cls.row(0).setTo(cv::Scalar(255, 200, 90));              // Sky (90,200,255)
  cv::Mat inst(10, 20, CV_8UC1, cv::Scalar(0));
  cls(cv::Rect(5, 2, 5, 5)).setTo(cv::Scalar(80, 127, 255));  // Car (255,127,80)
  inst(cv::Rect(5, 2, 5, 5)).setTo(4);                        // trackID 3 + 1
  std::snprintf(name, sizeof(name), "classgt_%05d.png", frame);
  REQUIRE(cv::imwrite((cdir / name).string(), cls));
  std::snprintf(name, sizeof(name), "instancegt_%05d.png", frame);
  REQUIRE(cv::imwrite((idir / name).string(), inst));
}

void write_pred(const fs::path& file, int car_track) {
  fs::create_directories(file.parent_path());
  cv::Mat m(10, 20, CV_16UC1, cv::Scalar(5 * 1000));  // Road
  m.row(0).setTo(1 * 1000);                           // Sky
  m(cv::Rect(5, 2, 5, 5)).setTo(12 * 1000 + car_track);
  REQUIRE(cv::imwrite(file.string(), m));
}

nlohmann::json load(const fs::path& p) {
  std::ifstream in(p);
  REQUIRE(in.good());
  nlohmann::json j;
  in >> j;
  return j;
}

}  // namespace

TEST_CASE("mopt eval: VKITTI2 ground truth against mopt PNGs paired by frame number") {
  const fs::path d = fs::path(MOPT_BINARY_DIR) / "test_eval_cli";
  fs::remove_all(d);
  const fs::path var = d / "gt/Scene01/clone";
  for (int f = 0; f < 3; ++f) write_gt(var, f);
  // Names differ in form and sort order; the last frame switches the car's id.
  const fs::path pred = d / "pred/Scene01/clone";
  write_pred(pred / "frame_0.png", 1);
  write_pred(pred / "1.png", 1);
  write_pred(pred / "000002.png", 2);
  const fs::path json = d / "out.json";
  auto r = run("--gt " + (d / "gt").string() + " --pred " + (d / "pred").string() + " --json " +
               json.string());
  INFO(r.output);
  REQUIRE(r.code == 0);
  CHECK(r.output.find("sPTQ") != std::string::npos);
  const auto j = load(json);
  CHECK(j["frames"] == 3);
  CHECK(j["sequences"] == 1);
  CHECK(j["classes"][12]["TP"] == 3);
  CHECK(j["classes"][12]["IDS"] == 1);
  CHECK(j["classes"][12]["PTQ"].get<double>() == Approx(2.0 / 3));
  CHECK(j["classes"][12]["MOTSA"].get<double>() == Approx(2.0 / 3));
  CHECK(j["classes"][5]["PQ"].get<double>() == Approx(1.0));
  // Road, Sky and Car are present; the 11 other classes are left out of the means.
  CHECK(j["all"]["num_classes"] == 3);
  CHECK(j["all"]["PTQ"].get<double>() == Approx((1.0 + 1.0 + 2.0 / 3) / 3));
  CHECK(j["all"]["sPTQ"].get<double>() == Approx((1.0 + 1.0 + 2.0 / 3) / 3));
  CHECK(j["all"]["PQ"].get<double>() == Approx(1.0));
  CHECK(j["all"]["mIoU"].get<double>() == Approx(1.0));
  CHECK(j["STQ"]["AQ"].get<double>() == Approx((50.0 / 75 * 50 / 75 + 25.0 / 75 * 25 / 75)));

  // GT scene folders that are symlinks to data elsewhere keep their own names (Scene01/clone,
  // Scene02/clone), so two of them still pair with their predictions by name.
  const fs::path linked = d / "gt_linked", pred2 = d / "pred2";
  fs::create_directories(linked);
  fs::create_directory_symlink(fs::absolute(d / "gt/Scene01"), linked / "Scene01");
  fs::create_directory_symlink(fs::absolute(d / "gt/Scene01"), linked / "Scene02");
  fs::create_directories(pred2);
  fs::copy(d / "pred", pred2, fs::copy_options::recursive);
  fs::rename(pred2 / "Scene01", pred2 / "Scene02");
  fs::copy(d / "pred/Scene01", pred2 / "Scene01", fs::copy_options::recursive);
  r = run("--gt " + linked.string() + "/ --pred " + pred2.string() + " --json " + json.string());
  INFO(r.output);
  REQUIRE(r.code == 0);
  CHECK(load(json)["sequences"] == 2);
  CHECK(load(json)["classes"][12]["IDS"] == 2);

  // The official script's convention: absent classes average in as 0.
  r = run("--gt " + (d / "gt").string() + " --pred " + (d / "pred").string() +
          " --absent-as-zero --no-vpq --json " + json.string());
  REQUIRE(r.code == 0);
  CHECK(load(json)["all"]["PQ"].get<double>() == Approx(3.0 / 14));

  // A missing prediction is an error that names the frame; --missing empty counts it as empty.
  fs::remove(pred / "1.png");
  r = run("--gt " + (d / "gt").string() + " --pred " + (d / "pred").string());
  CHECK(r.code != 0);
  CHECK(r.output.find("mopt: error: no prediction for 1 GT frame(s): 'Scene01/clone' frame 1") !=
        std::string::npos);
  r = run("--gt " + (d / "gt").string() + " --pred " + (d / "pred").string() +
          " --missing empty --json " + json.string());
  INFO(r.output);
  REQUIRE(r.code == 0);
  const auto j2 = load(json);
  CHECK(j2["classes"][12]["TP"] == 2);
  CHECK(j2["classes"][12]["FN"] == 1);
  CHECK(j2["classes"][12]["IDS"] == 1);  // frame 2 still compares with frame 0's id
  CHECK(j2["classes"][5]["FN"] == 1);
  CHECK(j2["info"]["missing_predictions"] == "1");

  // A broken prediction file: non-zero exit, the message names it.
  std::ofstream(pred / "1.png") << "not a png";
  r = run("--gt " + (d / "gt").string() + " --pred " + (d / "pred").string());
  CHECK(r.code != 0);
  CHECK(r.output.find("1.png") != std::string::npos);
  // Unknown options values are refused.
  r = run("--gt " + (d / "gt").string() + " --pred " + (d / "pred").string() + " --ids sometimes");
  CHECK(r.code != 0);
  CHECK(r.output.find("--ids must be") != std::string::npos);
}

TEST_CASE("mopt eval: KITTI-MOTS txt where a prediction file has no line for a frame") {
  const fs::path d = fs::path(MOPT_BINARY_DIR) / "test_eval_cli_mots";
  fs::remove_all(d);
  fs::create_directories(d / "gt");
  fs::create_directories(d / "pred");
  cv::Mat car(6, 8, CV_8UC1, cv::Scalar(0));
  car(cv::Rect(1, 1, 3, 3)).setTo(1);
  const std::string rle = mopt::eval::rle_encode(car);
  std::ofstream(d / "gt" / "0002.txt")
      << "0 1003 1 6 8 " << rle << "\n1 1003 1 6 8 " << rle << "\n";
  // Frame 1 has no line: the tracker saw nothing there, an empty prediction rather than a missing
  // one.
  std::ofstream(d / "pred" / "0002.txt") << "0 1017 1 6 8 " << rle << "\n";
  const fs::path json = d / "out.json";
  const auto r = run("--gt " + (d / "gt").string() + " --gt-format kitti-mots-txt --pred " +
                     (d / "pred").string() + " --json " + json.string());
  INFO(r.output);
  REQUIRE(r.code == 0);
  const auto j = load(json);
  CHECK(j["frames"] == 2);
  CHECK(j["classes"][1]["name"] == "car");
  CHECK(j["classes"][1]["TP"] == 1);
  CHECK(j["classes"][1]["FN"] == 1);
  CHECK(j["classes"][1]["MOTSA"].get<double>() == Approx(0.5));
  CHECK(j["info"]["missing_predictions"] == "0");
}
