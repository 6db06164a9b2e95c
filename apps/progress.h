// A one-line progress bar on stderr for long work (downloads, synthesis, training).
#pragma once

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <string>

namespace embody::apps {

class ProgressBar {
 public:
  explicit ProgressBar(bool enabled = true)
      : enabled_(enabled), interactive_(isatty(fileno(stderr))) {}
  void update(const std::string& stage, int done, int total) {
    if (!enabled_ || total <= 0) return;
    const auto now = std::chrono::steady_clock::now();
    if (stage != stage_) {
      if (!stage_.empty() && interactive_) std::fputc('\n', stderr);
      stage_ = stage;
      start_ = now;
      last_ = now;
    }
    // Redrawn in place ten times a second on a terminal; in a log (CI), a line every ten
    // seconds and one when the stage ends.
    const auto interval =
        interactive_ ? std::chrono::milliseconds(100) : std::chrono::milliseconds(10000);
    if (done < total && now - last_ < interval && !(interactive_ && done == 1)) return;
    last_ = now;
    const double elapsed = std::chrono::duration<double>(now - start_).count();
    const double eta = done > 0 ? elapsed * (total - done) / done : 0.0;
    const int width = 30, filled = width * done / total;
    if (interactive_) std::fputc('\r', stderr);
    std::fprintf(stderr, "%-9s [%s%s] %d/%d  %.1fs elapsed, %.1fs left ", stage.c_str(),
                 std::string(filled, '#').c_str(), std::string(width - filled, '.').c_str(), done,
                 total, elapsed, eta);
    if (!interactive_ || done == total) std::fputc('\n', stderr);
    if (done == total) stage_.clear();
    std::fflush(stderr);
  }

 private:
  bool enabled_, interactive_;
  std::string stage_;
  std::chrono::steady_clock::time_point start_{}, last_{};
};

}  // namespace embody::apps
