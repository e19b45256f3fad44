// Progress of long work: a bar with an ETA on a terminal, plain log lines otherwise.
#pragma once

#include <chrono>
#include <cstdint>
#include <string>

namespace m23 {

class Progress {
 public:
  /// `label` names the work ("rendering views"); `total` counts its steps.
  Progress(std::string label, int64_t total);
  ~Progress();

  /// Marks `done` steps complete (monotonic); redraws at most every 100 ms on a terminal, logs
  /// at every 10% otherwise.
  void Update(int64_t done);
  void Step() { Update(done_ + 1); }
  /// Closes the bar (also done by the destructor).
  void Finish();

 private:
  std::string label_;
  int64_t total_;
  int64_t done_ = 0;
  bool tty_;
  bool finished_ = false;
  bool drawn_ = false;  // a bar is on the terminal line
  int last_decile_ = -1;
  std::chrono::steady_clock::time_point start_, last_draw_;
};

}  // namespace m23
