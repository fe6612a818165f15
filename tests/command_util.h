// Running the CLI (or any shell command) from a test: exit code and combined stdout + stderr; and
// the scratch folders and file reads such tests use.
#pragma once

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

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

// Starts `cmd` (through /bin/sh, exec'd: the pid is the command's) with stdout and stderr to
// `log`, so that a test can signal it. SIGINT and SIGTERM start at their defaults: an ignored
// SIGINT would stay ignored across exec.
inline pid_t spawn_command(const std::string& cmd, const std::filesystem::path& log) {
  const std::string full = "exec " + cmd + " > " + quote(log) + " 2>&1";
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::signal(SIGINT, SIG_DFL);
    ::signal(SIGTERM, SIG_DFL);
    ::execl("/bin/sh", "sh", "-c", full.c_str(), static_cast<char*>(nullptr));
    ::_exit(127);
  }
  return pid;
}

// The exit status of a spawned command; -1 if it did not exit normally.
inline int wait_exit(pid_t pid) {
  int st = 0;
  if (::waitpid(pid, &st, 0) != pid) return -2;
  return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

// A fresh folder <tmp>/mopt_test_<name>_<pid>, removed with everything in it at scope exit.
struct TempDir {
  std::filesystem::path path;
  explicit TempDir(const std::string& name) {
    path = std::filesystem::temp_directory_path() /
           ("mopt_test_" + name + "_" + std::to_string(::getpid()));
    std::filesystem::remove_all(path);
    std::filesystem::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
};

// A whole file as bytes ("" if it cannot be read).
inline std::string read_file_bytes(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace mopt::test
