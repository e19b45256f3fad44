#include "core/progress.h"

#include <unistd.h>

#include <algorithm>
#include <cstdio>

#include "core/logging.h"

namespace m23 {

Progress::Progress(std::string label, int64_t total)
    : label_(std::move(label)),
      total_(std::max<int64_t>(total, 1)),
      tty_(::isatty(STDERR_FILENO) != 0),
      start_(std::chrono::steady_clock::now()),
      last_draw_(start_) {}

Progress::~Progress() {
  Finish();
}

void Progress::Update(int64_t done) {
  done_ = std::clamp<int64_t>(done, done_, total_);
  const auto now = std::chrono::steady_clock::now();
  const double elapsed = std::chrono::duration<double>(now - start_).count();
  const double fraction = static_cast<double>(done_) / static_cast<double>(total_);
  const double eta = fraction > 0 ? elapsed * (1 - fraction) / fraction : 0;
  if (tty_) {
    if (now - last_draw_ < std::chrono::milliseconds(100) && done_ < total_) return;
    last_draw_ = now;
    drawn_ = true;
    const int width = 30, filled = static_cast<int>(fraction * width);
    std::fprintf(stderr, "\r%s [%.*s%*s] %3d%% %lld/%lld  ETA %4.0fs", label_.c_str(), filled,
                 "==============================", width - filled, "", static_cast<int>(fraction * 100),
                 static_cast<long long>(done_), static_cast<long long>(total_), eta);
    std::fflush(stderr);
  } else {
    const int decile = static_cast<int>(fraction * 10);
    if (decile == last_decile_) return;
    last_decile_ = decile;
    GetLogger("progress")
        ->info("{}: {}/{} ({}%), {:.1f}s elapsed, ETA {:.0f}s", label_, done_, total_, decile * 10, elapsed, eta);
  }
}

void Progress::Finish() {
  if (finished_) return;
  finished_ = true;
  if (tty_ && drawn_) std::fprintf(stderr, "\n");
}

}  // namespace m23
