// Time, the one convention for each use: wall time of a step on the monotonic clock, in seconds;
// moments recorded in files and logs as UTC ISO 8601 with milliseconds.
#pragma once

#include <chrono>
#include <string>

namespace m23 {

using SteadyClock = std::chrono::steady_clock;

/// Seconds from `start` (taken with SteadyClock::now()) to now.
inline double SecondsSince(SteadyClock::time_point start) {
  return std::chrono::duration<double>(SteadyClock::now() - start).count();
}

/// The current time as UTC ISO 8601 with milliseconds, e.g. "2026-12-20T01:56:34.120Z".
std::string UtcTimestampNow();

}  // namespace m23
