// Benchmark of photometric stereo: the solvers against an in-run batched reference (what numpy
// does: convert, average the channels, one matrix product with the lights' pseudo-inverse, no
// masking), at the size of a DSLR session (24 megapixels x 32 lights, 16-bit colour), and from
// files against decoding them alone.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>

#include "core/json.h"
#include "core/status.h"

namespace m23 {

/// What to measure. Every field has a default; Check() names a bad one.
struct PsBenchOptions {
  int width = 6000;   ///< Full-size and files runs, pixels (> 0). 6000 x 4000 = 24 MP.
  int height = 4000;  ///< (> 0)
  int lights = 32;    ///< Lights (>= 3).
  int channels = 3;   ///< 1 or 3.
  /// Solver of the full-size and files runs: "robust" or "l2".
  std::string method = "robust";
  /// Size of the comparison with the reference, pixels (> 0). Its images are generated into
  /// memory first (16-bit), so every solver and the reference read the same data.
  int reference_width = 1000;
  int reference_height = 1000;
  int tile_rows = 64;     ///< Band height (>= 1).
  int threads = 0;        ///< Threads of the multi-threaded runs (0: all cores).
  int repeats = 7;        ///< Rounds of every run at the reference size in turn; the fastest of each counts (>= 1).
  uint64_t seed = 1;      ///< Seed of the sensor noise.
  bool full_size = true;  ///< The full-size solve (generated band by band, not timed).
  bool files = true;      ///< The end-to-end run from 16-bit PNG files against decoding them.
  /// Where the files run writes its images and scratch file (about 8 GB at 24 MP x 32); empty:
  /// the system's temporary folder.
  std::filesystem::path scratch_dir;

  Status Check() const;
};

/// Runs the benchmark. Images are synthesised (an analytic sphere on a tilted plane, Lambertian,
/// per-channel albedo, seeded noise, quantised to 16 bits). JSON: `reference` and
/// `at_reference_size.{l2,robust}_{1_thread,all_threads}` (seconds, Mpixel-lights/s, mean error),
/// `ratios` (time over the reference's; 1-thread over all-threads), `full` (solve seconds, peak
/// RSS), `files` (decoding alone, whole and by rows; end to end by rows, and through the scratch
/// file in `files.through_scratch`; each over the faster decoding) and `targets` (each Done-when
/// bound of the photometric-stereo issue with the measured value and whether it holds).
StatusOr<Json> RunPhotometricBench(const PsBenchOptions& options);

}  // namespace m23
