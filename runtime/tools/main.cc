// The `mopt` command-line program: sub-commands live in cmd_*.cc.
#include <cstdio>
#include <exception>
#include <functional>
#include <string>
#include <vector>

#include "command.h"
#include "kernels/isa.h"
#include "mopt/error.h"
#include "mopt_version.h"

namespace {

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
         "; MOPT_ISA caps it)\n" + "threads: mopt's pool; an idle thread spins " +
         std::to_string(mopt::cli::global_options().spin_us) +
         " us before it sleeps (--spin-us before --version sets it)\ncompiler: " + MOPT_COMPILER +
         ", C++" + std::to_string(__cplusplus / 100 % 100) + ", " + MOPT_BUILD_TYPE + " build";
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"mopt: Multi-Object Panoptic Tracking runtime"};
  app.fallthrough();  // the global options are accepted after the sub-command too
  app.add_option("--spin-us", mopt::cli::global_options().spin_us,
                 "microseconds an idle kernel thread polls for work before it sleeps (default " +
                     std::to_string(mopt::kDefaultSpinMicroseconds) + "; 0 sleeps at once)")
      ->check(CLI::Range(0, 10000000));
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
