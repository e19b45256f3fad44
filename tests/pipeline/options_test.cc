// The option tables behind `process --config` and the merge commands' flags: every member of
// every option struct is in its table, and every tracked key of the config changes the parameters
// its step's stamp hashes (so the step runs again), and no earlier step's.
#include <gtest/gtest.h>

#include <fstream>

#include "bench/align_bench.h"
#include "capture/rig_config.h"
#include "capture/session/sequencer.h"
#include "core/file_util.h"
#include "pipeline/process.h"
#include "reconstruct/merge.h"
#include "reconstruct/photometric/photometric_stereo.h"
#include "tests/testing/testing.h"

namespace m23 {
namespace {

namespace fs = std::filesystem;

TEST(OptionTables, EveryMemberOfEveryOptionStructIsInItsTable) {
  EXPECT_EQ(TableSize(PsOptions{}), kMemberCount<PsOptions>);
  EXPECT_EQ(TableSize(AlignmentOptions{}), kMemberCount<AlignmentOptions>);
  EXPECT_EQ(TableSize(BlendingOptions{}), kMemberCount<BlendingOptions>);
  EXPECT_EQ(TableSize(SubdivisionOptions{}), kMemberCount<SubdivisionOptions>);
  EXPECT_EQ(TableSize(SnappingOptions{}), kMemberCount<SnappingOptions>);
  EXPECT_EQ(TableSize(EnhancementOptions{}), kMemberCount<EnhancementOptions>);
  EXPECT_EQ(TableSize(FrameCheckOptions{}), kMemberCount<FrameCheckOptions>);
  EXPECT_EQ(TableSize(CaptureSettings{}), kMemberCount<CaptureSettings>);  // the rig profile's [capture]
  EXPECT_EQ(TableSize(SphereSettings{}), kMemberCount<SphereSettings>);    // ... and [spheres]
  EXPECT_EQ(TableSize(virtual_rig::VirtualSceneOptions{}),
            kMemberCount<virtual_rig::VirtualSceneOptions>);                                 // [virtual]
  EXPECT_EQ(TableSize(CameraOptions{}), kMemberCount<CameraOptions>);                        // ... [camera]
  EXPECT_EQ(TableSize(LightControllerOptions{}), kMemberCount<LightControllerOptions>);      // [lights.controller]
  EXPECT_EQ(TableSize(bench::AlignBenchOptions{}), kMemberCount<bench::AlignBenchOptions>);  // bench align
  // MergeOptions' own table, and its five option structs (each with its table above).
  EXPECT_EQ(TableSize(MergeOptions{}) + 5, kMemberCount<MergeOptions>);
}

// A valid value other than `value` for a field with `spec`, as TOML.
std::string OtherValue(const Json& value, const Opt& spec) {
  if (value.is_boolean()) return value.get<bool>() ? "false" : "true";
  if (value.is_string()) {
    for (const std::string& c : spec.choices()) {
      if (c != value.get<std::string>()) return "\"" + c + "\"";
    }
    return "\"" + value.get<std::string>() + "x\"";
  }
  if (value.is_number_integer()) {
    const int v = value.get<int>();
    return std::to_string(spec.Admits(static_cast<double>(v + 1)) ? v + 1 : v - 1);
  }
  const double v = value.get<double>();
  for (double c : {v * 1.5, v + 0.5, v * 0.5, v - 0.5, v * 0.9}) {
    if (c != v && spec.Admits(c)) return Json(c).dump();
  }
  ADD_FAILURE() << "no other value in " << spec.Expected() << " than " << v;
  return value.dump();
}

TEST(OptionTables, EveryTrackedConfigKeyChangesItsStepsStampAndNoEarlierOne) {
  const auto defaults = ProcessStepParameters({});
  ASSERT_TRUE(defaults.ok()) << defaults.status().message();
  const std::vector<std::string>& steps = ProcessSteps();
  const fs::path dir = testing::MakeTempDir("option_tables");
  const std::vector<ProcessConfigField> fields = ProcessConfigFields();
  ASSERT_GT(fields.size(), 50u);
  int tracked = 0;
  for (const ProcessConfigField& f : fields) {
    const std::string text =
        "[" + f.table + "]\n" + f.field.key + " = " + OtherValue(f.field.value, f.field.spec) + "\n";
    const fs::path config = dir / "c.toml";
    ASSERT_TRUE(WriteFileAtomic(config, text).ok());
    const auto changed = ProcessStepParameters(config);
    ASSERT_TRUE(changed.ok()) << text << changed.status().message();
    const auto owner = std::find(steps.begin(), steps.end(), f.step);
    ASSERT_NE(owner, steps.end()) << f.step;
    for (auto s = steps.begin(); s != steps.end(); ++s) {
      const bool differs = (*changed)[*s] != (*defaults)[*s];
      if (s == owner) {
        EXPECT_EQ(differs, f.field.spec.tracked()) << text << "step " << *s;
      } else if (s < owner || !f.field.spec.tracked()) {
        EXPECT_FALSE(differs) << text << "step " << *s;
      }
    }
    tracked += f.field.spec.tracked();
  }
  EXPECT_GT(tracked, 40);
}

TEST(OptionTables, ABadValueNamesTheFileTableAndKey) {
  const fs::path config = testing::MakeTempDir("option_tables_bad") / "bad.toml";
  ASSERT_TRUE(WriteFileAtomic(config, "[ps]\ntukey_c = -1\n").ok());
  EXPECT_EQ(ProcessStepParameters(config).status().message(), config.string() + ": ps: tukey_c: must be > 0, got -1.0");
  ASSERT_TRUE(WriteFileAtomic(config, "[enhance]\nmotion = \"sideways\"\n").ok());
  EXPECT_EQ(ProcessStepParameters(config).status().message(),
            config.string() + ": enhance: motion: must be 'free' or 'normal', got 'sideways'");
}

}  // namespace
}  // namespace m23
