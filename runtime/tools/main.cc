// The `mopt` command-line program: sub-commands live in cmd_*.cc.
#include <unistd.h>

#include <cctype>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <functional>
#include <string>
#include <vector>

#include "command.h"
#include "kernels/isa.h"
#include "mopt/error.h"
#include "mopt_version.h"

namespace {

// What this process's libgomp was started with (see apply_spin_count).
std::string spin_text() {
  if (const char* p = std::getenv("OMP_WAIT_POLICY")) return std::string("as OMP_WAIT_POLICY=") + p;
  if (const char* c = std::getenv("GOMP_SPINCOUNT"))
    return std::string(c) + " iterations (GOMP_SPINCOUNT)";
  return "libgomp's default";
}

// Version, git revision at configure time, the kernel ISA this process uses, compiler, build.
std::string version_text() {
  namespace k = mopt::kernels;
  std::string isa;
  try {
    isa = k::isa_name(k::default_isa());
  } catch (const std::exception& e) {  // a bad MOPT_ISA: said here, an error in any command
    isa = std::string("? (") + e.what() + ")";
  }
  return std::string("mopt ") + MOPT_VERSION + " (git " + MOPT_GIT_REVISION + ")\n" +
         "kernels: " + isa + " (this CPU: up to " + k::isa_name(k::detected_isa()) +
         "; MOPT_ISA caps it)\n" + "threads: OpenMP, idle threads spin " + spin_text() +
         "\ncompiler: " + MOPT_COMPILER + ", C++" + std::to_string(__cplusplus / 100 % 100) + ", " +
         MOPT_BUILD_TYPE + " build";
}

// How long an idle OpenMP thread spins before it sleeps, in libgomp's spin iterations. libgomp's
// own default (300 000) lets a waiting thread hold its core for a scheduler slice: when another
// program wants the cores, 2 threads ran 20 times slower than 1. 1000 keeps the idle speed.
constexpr const char* kDefaultSpinCount = "1000";

// libgomp reads its spin budget once, when it is loaded, and has no call to change it later: the
// only way to set it for this process is its environment at start. So mopt sets GOMP_SPINCOUNT
// (from --spin-count, else the default) and executes itself again, once. A GOMP_SPINCOUNT or
// OMP_WAIT_POLICY the user set wins and nothing is re-executed.
void apply_spin_count(int argc, char** argv) {
  if (std::getenv("GOMP_SPINCOUNT") || std::getenv("OMP_WAIT_POLICY")) return;
  std::string count = kDefaultSpinCount;
  for (int i = 1; i < argc; ++i) {
    const char* a = argv[i];
    if (std::strcmp(a, "--spin-count") == 0 && i + 1 < argc)
      count = argv[i + 1];
    else if (std::strncmp(a, "--spin-count=", 13) == 0)
      count = a + 13;
  }
  for (char c : count)
    if (!std::isdigit(static_cast<unsigned char>(c))) return;  // CLI11 reports the bad value
  if (count.empty()) return;
  ::setenv("GOMP_SPINCOUNT", count.c_str(), 1);
  ::execv("/proc/self/exe", argv);  // returns only on failure: go on with libgomp's default
}

}  // namespace

int main(int argc, char** argv) {
  apply_spin_count(argc, argv);
  CLI::App app{"mopt: Multi-Object Panoptic Tracking runtime"};
  // Accepted anywhere on the command line (the value was used before parsing, above).
  app.fallthrough();
  unsigned long spin_count = 0;
  app.add_option(
      "--spin-count", spin_count,
      std::string("OpenMP spin iterations of an idle thread before it sleeps (default ") +
          kDefaultSpinCount +
          "; 0 sleeps at once; GOMP_SPINCOUNT or OMP_WAIT_POLICY in the environment "
          "win)");
  app.require_subcommand(1);
  app.set_version_flag("--version", std::function<std::string()>(version_text),
                       "print the version, git revision, kernel ISA and compiler");
  std::vector<std::pair<CLI::App*, std::function<int()>>> runners;
  for (auto& setup : mopt::cli::CommandRegistry::all()) {
    size_t before = app.get_subcommands({}).size();
    auto run = setup(app);
    auto subs = app.get_subcommands({});
    if (subs.size() > before) runners.emplace_back(subs.back(), std::move(run));
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  try {
    for (auto& [sub, run] : runners) {
      if (sub->parsed()) return run();
    }
  } catch (const mopt::Error& e) {
    std::fprintf(stderr, "mopt: error: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "mopt: error: %s\n", e.what());
    return 1;
  }
  return 1;
}
