// Graphs the CLI tests export with the Python exporter, each made once per build directory.
#pragma once

#include <unistd.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <string>

#include "command_util.h"

namespace mopt::test {

// Runs `/usr/bin/python3 -m mopt_export ARGS --out PATH` unless PATH exists. ctest runs the cases
// of a program in parallel: each process exports to its own file, then renames it into place.
inline CommandResult export_graph_once(const std::filesystem::path& path, const std::string& args) {
  namespace fs = std::filesystem;
  fs::create_directories(path.parent_path());
  if (fs::exists(path)) return {0, ""};
  const fs::path part = path.string() + "." + std::to_string(::getpid()) + ".part";
  const CommandResult r = run_command(
      "cd " + quote(fs::path(MOPT_SOURCE_DIR) / "exporter") +
          " && MOPT_FB_PYTHON=" + quote(fs::path(MOPT_BINARY_DIR) / "generated" / "python") +
          " /usr/bin/python3 -m mopt_export " + args + " --out " + quote(part),
      part.string() + ".log");
  if (r.code == 0) fs::rename(part, path);
  return r;
}

// The 64x128 tiny camera graph (seed 0), else the committed 60x120 fixture when the exporter
// cannot run.
inline std::string tiny_graph() {
  static std::string path;
  if (!path.empty()) return path;
  const std::filesystem::path g =
      std::filesystem::path(MOPT_BINARY_DIR) / "test-data" / "cli_run" / "tiny_64x128.mopt";
  const CommandResult r =
      export_graph_once(g, "--arch tiny --size 128x64 --max-det 20 --random-seed 0");
  if (r.code != 0) {
    WARN("exporter unavailable, using the committed 60x120 fixture: " << r.out);
    return path = std::string(MOPT_SOURCE_DIR) + "/tests/fixtures/tiny/graph.mopt";
  }
  return path = g.string();
}

// A random-weight tiny LiDAR graph: 5 channels, the 64x2048 range image, seed 0.
inline std::string tiny_lidar_graph() {
  static std::string path;
  if (!path.empty()) return path;
  const std::filesystem::path g = std::filesystem::path(MOPT_BINARY_DIR) / "test-data" /
                                  "cli_lidar" / "tiny_lidar_64x2048.mopt";
  const CommandResult r = export_graph_once(
      g, "--arch tiny --classes semantickitti --size 2048x64 --max-det 20 --random-seed 0");
  INFO(r.out);
  REQUIRE(r.code == 0);
  return path = g.string();
}

}  // namespace mopt::test
