#include "bench/paper_bench.h"

#include <gtest/gtest.h>

#include "reconstruct/synthetic.h"
#include "tests/testing/testing.h"

namespace m23 {
namespace {

PaperBenchOptions Tiny(const std::string& scene) {
  PaperBenchOptions options;
  options.scene = scene;
  options.level = scene == "cube" ? 3 : 4;
  options.views = 2;
  options.width = 160;
  options.height = 120;
  options.ours.enhancement.iterations = 2;
  options.exact_ours.iterations = 3;
  options.poisson.iterations = 1;
  options.nehab.iterations = 1;
  options.evaluation.samples = 5000;
  return options;
}

void ExpectMethodKeys(const Json& out, bool dihedral, const std::vector<std::string>& expected) {
  ASSERT_TRUE(out.contains("methods")) << out.dump(2);
  ASSERT_EQ(out["methods"].size(), expected.size());
  std::vector<std::string> names;
  for (const auto& m : out["methods"]) {
    names.push_back(m["name"]);
    for (const char* key :
         {"rms_over_radius", "mean_over_radius", "p95_over_radius", "normal_mean_deg", "seconds", "peak_rss_mb"}) {
      ASSERT_TRUE(m.contains(key)) << key;
      EXPECT_TRUE(m[key].is_number()) << key;
      EXPECT_GE(m[key].get<double>(), 0) << key;
    }
    EXPECT_EQ(m.contains("edge_dihedral_error_deg"), dihedral);
  }
  EXPECT_EQ(names, expected);
  EXPECT_TRUE(out["ratios"]["ours_over_poisson_rms"].is_number());
  EXPECT_TRUE(out["ratios"]["ours_over_nehab_rms"].is_number());
}

TEST(PaperBench, WithMapsOursBeatsTheCoarseMeshAndBothBaselines) {
  PaperBenchOptions options = Tiny("bumpy");
  options.ours.skip_alignment = true;  // the true poses: the geometry step alone
  options.width = 320;
  options.height = 240;
  const auto out = RunPaperBench(options);
  ASSERT_TRUE(out.ok()) << out.status().ToString();
  ExpectMethodKeys(*out, false, {"ours", "poisson", "nehab"});
  EXPECT_EQ((*out)["input"]["views"].size(), 2u);
  EXPECT_EQ((*out)["methods"][0]["details"]["passes"].size(), 1u);
  // Errors against the truth: every method's, and the coarse mesh's.
  const Json& coarse = (*out)["coarse"];
  for (const Json& m : (*out)["methods"]) {
    std::printf("measured %s: rms %.5f (coarse %.5f), normals %.2f deg (coarse %.2f)\n",
                m["name"].get<std::string>().c_str(), m["rms_over_radius"].get<double>(),
                coarse["rms_over_radius"].get<double>(), m["normal_mean_deg"].get<double>(),
                coarse["normal_mean_deg"].get<double>());
  }
  // At the true poses (measured: ours 0.88 of the coarse rms and 0.49 of its normal error; Nehab
  // 0.74, Poisson 0.85 of the normal error) ours must beat the coarse mesh and both baselines.
  const Json& ours = (*out)["methods"][0];
  EXPECT_LT(ours["rms_over_radius"].get<double>(), 0.95 * coarse["rms_over_radius"].get<double>());
  EXPECT_LT(ours["normal_mean_deg"].get<double>(), 0.6 * coarse["normal_mean_deg"].get<double>());
  for (int i : {1, 2}) {
    const Json& baseline = (*out)["methods"][i];
    EXPECT_LT(baseline["normal_mean_deg"].get<double>(), coarse["normal_mean_deg"].get<double>()) << baseline["name"];
    EXPECT_LT(ours["normal_mean_deg"].get<double>(), baseline["normal_mean_deg"].get<double>()) << baseline["name"];
  }
}

TEST(PaperBench, CubeReportsEdgeDihedralErrorsAndWritesTheReport) {
  PaperBenchOptions options = Tiny("cube");
  options.report_dir = (testing::MakeTempDir("paper_bench") / "report").string();
  const auto out = RunPaperBench(options);
  ASSERT_TRUE(out.ok()) << out.status().ToString();
  ExpectMethodKeys(*out, true, {"ours", "ours_vertex_targets", "poisson", "nehab"});
  // The input is the truth itself: no error, sharp edges.
  EXPECT_LT((*out)["coarse"]["rms_over_radius"].get<double>(), 1e-6);  // float sampling
  EXPECT_LT((*out)["coarse"]["edge_dihedral_error_deg"].get<double>(), 1e-6);
  // Ours is given the cube's own face normals: it keeps the cube as it is.
  EXPECT_LT((*out)["methods"][0]["rms_over_radius"].get<double>(), 1e-6);
  EXPECT_LT((*out)["methods"][0]["edge_dihedral_error_deg"].get<double>(), 0.01);
  for (const char* file : {"index.html", "ours_heatmap.png", "poisson_shaded.png", "nehab_heatmap.png"}) {
    EXPECT_TRUE(std::filesystem::exists(std::filesystem::path(options.report_dir) / file)) << file;
  }
}

// Scale mode's subdivision: the count reached exactly (one vertex per split edge), both meshes
// still sharing their faces, every old vertex where it was, and the same splits made in both (the
// coarse copy, the truth scaled by 0.9, stays the truth scaled by 0.9).
TEST(PaperBench, SubdivideAlikeKeepsBothSurfaces) {
  SimulateOptions o;
  o.scene = "bumpy";
  o.level = 2;
  const auto truth0 = MakeSceneMesh(o);
  ASSERT_TRUE(truth0.ok());
  Mesh truth = *truth0, coarse = *truth0;
  for (auto& v : coarse.vertices) v *= 0.9;  // another shape on the same faces
  const size_t n0 = truth.vertices.size();   // 162
  ASSERT_TRUE(SubdivideAlike(1000, &truth, &coarse).ok());
  EXPECT_EQ(truth.vertices.size(), 1000u);  // 162, every edge (642), then the 358 longest
  EXPECT_EQ(truth.faces, coarse.faces);
  for (size_t i = 0; i < n0; ++i) EXPECT_EQ(truth.vertices[i], truth0->vertices[i]);
  for (size_t i = n0; i < truth.vertices.size(); ++i) {
    EXPECT_LT((coarse.vertices[i] - 0.9 * truth.vertices[i]).norm(), 1e-12);
  }
  ASSERT_TRUE(SubdivideAlike(10, &truth, &coarse).ok());  // already there: nothing to do
  EXPECT_EQ(truth.vertices.size(), 1000u);
  Mesh other = *truth0;
  EXPECT_EQ(SubdivideAlike(2000, &truth, &other).code(), StatusCode::kInvalidInput);  // different faces
}

// Issue 15's measure of what the alignment costs the result: ours from initial poses off by 3
// degrees and 0.02 of the size (tied views), against the same pipeline from the true poses.
TEST(PaperBench, OursAtTheTruePosesMeasuresWhatTheAlignmentCosts) {
  PaperBenchOptions options = Tiny("bumpy");
  options.width = 320;
  options.height = 240;
  options.tied = true;
  options.init_rot_deg = 3;
  options.init_trans_frac = 0.02;
  options.methods = {"ours", "ours_true_poses"};
  const auto out = RunPaperBench(options);
  ASSERT_TRUE(out.ok()) << out.status().ToString();
  ASSERT_EQ((*out)["methods"].size(), 2u);
  const Json& aligned = (*out)["methods"][0];
  const Json& truth = (*out)["methods"][1];
  EXPECT_EQ(truth["name"], "ours_true_poses");
  // Where each started: the true poses exactly, and poses the alignment had to find.
  EXPECT_EQ(truth["details"]["passes"][0]["worst_rotation_error_deg"].get<double>(), 0.0);
  EXPECT_EQ(truth["details"]["passes"][0]["worst_translation_error_frac"].get<double>(), 0.0);
  const double aligned_rot = aligned["details"]["passes"][0]["worst_rotation_error_deg"].get<double>();
  // The bumpy sphere's rotation is weakly determined (measured 2.36 degrees left of 3), but
  // aligning must reduce it; the surface barely depends on it.
  EXPECT_GT(aligned_rot, 0.0);
  EXPECT_LT(aligned_rot, 2.8);
  const Json& ratios = (*out)["ratios"];
  const double coarse = (*out)["coarse"]["rms_over_radius"].get<double>();
  const double ours_ratio = ratios["ours_over_coarse_rms"].get<double>();
  const double true_ratio = ratios["ours_true_poses_over_coarse_rms"].get<double>();
  std::printf("measured: ours %.4f of the coarse rms, at the true poses %.4f; worst view %.3f deg\n", ours_ratio,
              true_ratio, aligned_rot);
  EXPECT_NEAR(ours_ratio, aligned["rms_over_radius"].get<double>() / coarse, 1e-12);
  EXPECT_NEAR(true_ratio, truth["rms_over_radius"].get<double>() / coarse, 1e-12);
  EXPECT_NEAR(ratios["alignment_cost_of_coarse_rms"].get<double>(), ours_ratio - true_ratio, 1e-12);
  EXPECT_NEAR(ratios["alignment_cost_normal_mean_deg"].get<double>(),
              aligned["normal_mean_deg"].get<double>() - truth["normal_mean_deg"].get<double>(), 1e-12);
  // Both improve on the coarse mesh (measured 0.882 at the true poses), and aligning costs the
  // result little: measured 0.0077 of the coarse rms, against the 0.02 issue 15 allows.
  EXPECT_LT(true_ratio, 0.95);
  EXPECT_LT(std::abs(ours_ratio - true_ratio), 0.02);
}

TEST(PaperBench, RejectsUnknownMethod) {
  PaperBenchOptions options;
  options.methods = {"ours", "marching"};
  EXPECT_EQ(RunPaperBench(options).status().message(),
            "methods: unknown method 'marching' (expected ours, ours_true_poses, poisson or nehab)");
  options = Tiny("cube");
  options.methods = {"ours_true_poses"};
  EXPECT_EQ(RunPaperBench(options).status().message(),
            "methods: ours_true_poses needs maps and poses (not the cube, not exact_normals)");
  options = Tiny("bumpy");
  options.methods = {"ours", "ours_true_poses"};
  options.ours.skip_alignment = true;
  EXPECT_EQ(RunPaperBench(options).status().message(),
            "methods: ours_true_poses repeats ours when ours starts at the true poses (--true-poses)");
}

}  // namespace
}  // namespace m23
