// The photometric benchmark's plumbing at a small size (the real sizes are `merge23d bench ps`,
// whose speed and memory targets are printed there, not asserted here).
#include "bench/ps_bench.h"

#include <gtest/gtest.h>

#include "tests/testing/testing.h"

namespace m23 {
namespace {

TEST(PhotometricBench, SmallRunReportsRatiosAccuracyAndTargets) {
  PsBenchOptions o;
  o.width = 320;
  o.height = 240;
  o.reference_width = 160;
  o.reference_height = 120;
  o.lights = 12;
  o.repeats = 1;
  o.scratch_dir = testing::MakeTempDir("ps_bench");
  auto report = RunPhotometricBench(o);
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  const Json& r = *report;
  EXPECT_GT(r["reference"]["solve_seconds"].get<double>(), 0);
  EXPECT_GT(r["ratios"]["robust_1_thread_time_over_reference"].get<double>(), 0);
  EXPECT_GT(r["files"]["decode_alone_seconds"].get<double>(), 0);
  EXPECT_GT(r["files"]["end_to_end_over_decode"].get<double>(), 0);
  // The reference masks nothing, so the sphere's attached shadows bias it (measured 1.86 degrees
  // here, 2.42 at 1 MP); a wrong product (a transposed pseudo-inverse) is tens of degrees off.
  EXPECT_LT(r["reference"]["mean_error_deg"].get<double>(), 5.0);
  // Noise of 40 counts in 60000 (std about 16): every solver and the files run far under a degree.
  for (const char* run : {"l2_1_thread", "l2_all_threads", "robust_1_thread", "robust_all_threads"}) {
    EXPECT_LT(r["at_reference_size"][run]["mean_error_deg"].get<double>(), 0.1) << run;
  }
  EXPECT_LT(r["full"]["mean_error_deg"].get<double>(), 0.1);
  EXPECT_LT(r["files"]["mean_error_deg"].get<double>(), 0.1);
  // The files decoded by rows and through the scratch file are the same pixels: the same result.
  EXPECT_DOUBLE_EQ(r["files"]["mean_error_deg"].get<double>(),
                   r["files"]["through_scratch"]["mean_error_deg"].get<double>());
  EXPECT_EQ(r["targets"].size(), 7u);
  // The files and their scratch are removed.
  EXPECT_TRUE(std::filesystem::is_empty(o.scratch_dir));
}

TEST(PhotometricBench, OptionsNameTheBadField) {
  PsBenchOptions o;
  o.repeats = 0;
  EXPECT_NE(o.Check().message().find("'repeats'"), std::string::npos);
}

}  // namespace
}  // namespace m23
