// The `mopt` command-line program: sub-commands live in cmd_*.cc.
#include <cstdio>
#include <exception>
#include <functional>
#include <vector>

#include "command.h"
#include "mopt/error.h"

int main(int argc, char** argv) {
  CLI::App app{"mopt: Multi-Object Panoptic Tracking runtime"};
  app.require_subcommand(1);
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
