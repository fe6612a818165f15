// The progress bar of `mopt run` (frames or scans): redrawn in place on a terminal, plain lines
// (at most one a second) otherwise.
#pragma once

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <string>

namespace mopt::run {

inline std::string fmt_time(double s) {
  if (!(s >= 0) || s > 359999) return "--:--";
  char buf[32];
  const int t = static_cast<int>(s + 0.5);
  if (t >= 3600)
    std::snprintf(buf, sizeof(buf), "%d:%02d:%02d", t / 3600, t / 60 % 60, t % 60);
  else
    std::snprintf(buf, sizeof(buf), "%02d:%02d", t / 60, t % 60);
  return buf;
}

// A bar that redraws itself on a terminal; plain lines (at most one a second) otherwise.
class Progress {
 public:
  using Clock = std::chrono::steady_clock;
  Progress(const std::string& mode, int64_t total, std::string unit = "frames")
      : total_(total), unit_(std::move(unit)), start_(Clock::now()) {
    tty_ = mode == "bar" || (mode == "auto" && isatty(fileno(stderr)));
    off_ = mode == "none";
  }
  void update(int64_t done, bool last) {
    if (off_) return;
    const double el = std::chrono::duration<double>(Clock::now() - start_).count();
    if (!last && el - last_print_ < (tty_ ? 0.1 : 1.0)) return;
    last_print_ = el;
    const double fps = el > 0 ? done / el : 0;
    const double eta = total_ > 0 && fps > 0 ? (total_ - done) / fps : -1;
    if (tty_) {
      std::string bar;
      if (total_ > 0) {
        const int w = 30, fill = static_cast<int>(w * std::min<double>(1.0, double(done) / total_));
        bar = "[" + std::string(fill, '#') + std::string(w - fill, '.') + "] ";
      }
      std::fprintf(stderr, "\r%s%lld/%s %s  %.1f/s  ETA %s   ", bar.c_str(),
                   static_cast<long long>(done), total_ > 0 ? std::to_string(total_).c_str() : "?",
                   unit_.c_str(), fps, fmt_time(eta).c_str());
      if (last) std::fprintf(stderr, "\n");
    } else {
      std::fprintf(stderr, "mopt run: %s %lld/%s, %.1f/s, ETA %s\n", unit_.c_str(),
                   static_cast<long long>(done), total_ > 0 ? std::to_string(total_).c_str() : "?",
                   fps, fmt_time(eta).c_str());
    }
    std::fflush(stderr);
  }
  // A message on its own line, without breaking the bar.
  void message(const std::string& m) {
    if (tty_ && !off_) std::fprintf(stderr, "\r\033[K");
    std::fprintf(stderr, "%s\n", m.c_str());
  }

 private:
  int64_t total_;
  std::string unit_;
  Clock::time_point start_;
  bool tty_ = false, off_ = false;
  double last_print_ = -1e9;
};

}  // namespace mopt::run
