// The benchmark's plumbing on a small size (the 24-megapixel run is `merge23d bench ps`; its
// memory bound is measured there, not here). DISABLED_FullSize runs the real size by hand:
//   build/tests/reconstruct_photometric_bench --gtest_also_run_disabled_tests --gtest_filter='*FullSize'
#include <gtest/gtest.h>

#include <iostream>

#include "reconstruct/photometric/ps_bench.h"

namespace m23 {
namespace {

TEST(PhotometricBench, SmallRunReportsSpeedRatiosAndAccuracy) {
  PsBenchOptions o;
  o.full_size = false;
  o.reference_width = 160;
  o.reference_height = 120;
  o.lights = 12;
  auto report = RunPhotometricBench(o);
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  const Json& r = *report;
  EXPECT_GT(r["reference"]["mpix_lights_per_s"].get<double>(), 0);
  EXPECT_GT(r["ratios"]["robust_all_threads_over_reference"].get<double>(), 0);
  // Noise of 40 counts in 60000: both solvers well under a degree on the analytic scene.
  EXPECT_LT(r["reference"]["mean_error_deg"].get<double>(), 0.5);
  EXPECT_LT(r["streamed_at_reference_size"]["robust_all_threads"]["mean_error_deg"].get<double>(), 0.5);
}

TEST(PhotometricBench, DISABLED_FullSize) {
  auto report = RunPhotometricBench(PsBenchOptions());
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  std::cout << report->dump(2) << std::endl;
}

}  // namespace
}  // namespace m23
