// Running the CLI (or any shell command) from a test: exit code and combined stdout + stderr.
#pragma once

#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace mopt::test {

struct CommandResult {
  int code;  // exit status, -1 if the command did not exit normally
  std::string out;
};

// Runs `cmd` with stdout and stderr redirected to `log`. ctest runs cases in parallel: give each
// case (or process) its own log.
inline CommandResult run_command(const std::string& cmd, const std::filesystem::path& log) {
  const int rc = std::system((cmd + " > '" + log.string() + "' 2>&1").c_str());
  std::ifstream in(log);
  std::stringstream ss;
  ss << in.rdbuf();
  return {WIFEXITED(rc) ? WEXITSTATUS(rc) : -1, ss.str()};
}

// A path quoted for the shell.
inline std::string quote(const std::filesystem::path& p) { return "'" + p.string() + "'"; }

}  // namespace mopt::test
