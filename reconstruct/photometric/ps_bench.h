// Benchmark of photometric stereo at the size of a DSLR session (24 megapixels x 32 lights,
// 16-bit colour), next to a straightforward reference measured in the same run.
#pragma once

#include <cstdint>
#include <string>

#include "core/json.h"
#include "core/status.h"

namespace m23 {

/// What to measure. Every field has a default; Check() names a bad one.
struct PsBenchOptions {
  int width = 6000;   ///< Full-size run, pixels (> 0). 6000 x 4000 = 24 MP.
  int height = 4000;  ///< (> 0)
  int lights = 32;    ///< Lights (>= 3).
  int channels = 3;   ///< 1 or 3.
  /// Solver of the full-size run: "robust" or "l2".
  std::string method = "robust";
  /// Size of the comparison with the in-memory reference (which holds every image as float),
  /// pixels (> 0); both solvers run on it, and ratios are per megapixel.
  int reference_width = 1000;
  int reference_height = 1000;
  int tile_rows = 64;     ///< Band height of the streamed runs (>= 1).
  int threads = 0;        ///< Threads of the streamed runs (0: all cores).
  uint64_t seed = 1;      ///< Seed of the sensor noise.
  bool full_size = true;  ///< false: skip the full-size run (quick check).

  Status Check() const;
};

/// Runs the benchmark. The images are synthesised band by band by a generator stack (an analytic
/// sphere on a tilted plane, Lambertian, per-channel albedo, seeded noise, quantised to 16 bits):
/// the timing covers radiometry and the solver, not image decoding or disk reads, which are
/// reported apart for the files path ("read_seconds" is the generator's share). Peak RSS
/// (VmHWM, reset between phases through /proc/self/clear_refs) is reported for each phase.
/// JSON fields: full.{megapixels, lights, seconds, solve_seconds, mpix_lights_per_s, peak_rss_mb,
/// mean_error_deg}, reference.{...}, streamed_at_reference_size.{l2, robust}, ratios.
StatusOr<Json> RunPhotometricBench(const PsBenchOptions& options);

}  // namespace m23
