// Wall time of a step, the one convention for timing runs: the monotonic clock, in seconds.
#pragma once

#include <chrono>

namespace m23 {

using SteadyClock = std::chrono::steady_clock;

/// Seconds from `start` (taken with SteadyClock::now()) to now.
inline double SecondsSince(SteadyClock::time_point start) {
  return std::chrono::duration<double>(SteadyClock::now() - start).count();
}

}  // namespace m23
