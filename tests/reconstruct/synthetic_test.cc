#include "reconstruct/synthetic.h"

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include "core/mesh_io.h"
#include "reconstruct/evaluation.h"
#include "tests/testing/testing.h"

namespace m23 {
namespace {
namespace fs = std::filesystem;

SimulateOptions Small(const std::string& scene) {
  SimulateOptions o;
  o.scene = scene;
  o.views = 3;
  o.width = 160;
  o.height = 120;
  o.level = 4;
  return o;
}

std::string Bytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

TEST(Synthetic, SameSeedSameBytesOtherSeedOtherNoise) {
  const fs::path dir = testing::MakeTempDir("synthetic");
  SimulateOptions o = Small("bumpy");
  o.init_rot_deg = 5;
  o.init_trans_frac = 0.05;
  for (const char* name : {"a", "b"}) {
    auto scene = Simulate(o);
    ASSERT_TRUE(scene.ok()) << scene.status().ToString();
    ASSERT_TRUE(WriteSyntheticScene(*scene, o, dir / name).ok());
  }
  for (const char* file : {"truth.ply", "coarse.ply", "scene.json", "views/001/normals.exr", "views/001/mask.png",
                           "views/001/camera.json", "views/002/normals_preview.png"}) {
    EXPECT_EQ(Bytes(dir / "a" / file), Bytes(dir / "b" / file)) << file;
  }
  o.seed = 2;
  auto other = Simulate(o);
  ASSERT_TRUE(other.ok());
  ASSERT_TRUE(WriteSyntheticScene(*other, o, dir / "c").ok());
  EXPECT_NE(Bytes(dir / "a" / "views/001/normals.exr"), Bytes(dir / "c" / "views/001/normals.exr"));
  EXPECT_EQ(Bytes(dir / "a" / "truth.ply"), Bytes(dir / "c" / "truth.ply"));
}

TEST(Synthetic, NoiseAndPerturbationHaveTheRequestedSize) {
  SimulateOptions o = Small("sphere");
  o.noise_deg = 2.0;
  o.init_rot_deg = 5.0;
  o.init_trans_frac = 0.05;
  o.map_normals = "smooth";
  auto scene = Simulate(o);
  ASSERT_TRUE(scene.ok());
  SimulateOptions clean = o;
  clean.noise_deg = 0;
  auto reference = Simulate(clean);
  ASSERT_TRUE(reference.ok());
  double sum2 = 0;
  int n = 0;
  for (size_t v = 0; v < scene->views.size(); ++v) {
    const SyntheticView& view = scene->views[v];
    // Initial pose: rotation error exactly 5 degrees, translation about the centre 0.05 x size.
    EXPECT_NEAR(RotationDifferenceDeg(view.cam_from_world_true.rotation, view.cam_from_world_init.rotation), 5.0, 1e-9);
    const Eigen::Vector3d c = scene->bounding_sphere.center;
    const Eigen::Vector3d moved = view.cam_from_world_true.Inverse() * (view.cam_from_world_init * c);
    EXPECT_NEAR((moved - c).norm(), 0.05 * 2 * scene->bounding_sphere.radius, 1e-9);
    const cv::Mat& a = view.normal_map.normals;
    const cv::Mat& b = reference->views[v].normal_map.normals;
    for (int y = 0; y < a.rows; ++y) {
      for (int x = 0; x < a.cols; ++x) {
        if (!view.normal_map.mask.at<uint8_t>(y, x)) continue;
        const cv::Vec3f p = a.at<cv::Vec3f>(y, x), q = b.at<cv::Vec3f>(y, x);
        const double angle = AngleBetweenDeg({p[0], p[1], p[2]}, {q[0], q[1], q[2]});
        sum2 += angle * angle;
        ++n;
      }
    }
  }
  // Tilts of sigma 2 degrees on each of two tangent axes: RMS angle 2 * sqrt(2).
  EXPECT_NEAR(std::sqrt(sum2 / n), 2.0 * std::sqrt(2.0), 0.05);
}

TEST(Synthetic, NoiselessMapsMatchTheTruthRender) {
  SimulateOptions o = Small("cube");
  o.noise_deg = 0;
  auto scene = Simulate(o);
  ASSERT_TRUE(scene.ok());
  // Cube maps use face normals: every valid pixel is one of the six axis directions.
  const SyntheticView& view = scene->views[0];
  const Eigen::Matrix3d r = view.cam_from_world_true.RotationMatrix();
  int checked = 0;
  for (int y = 0; y < view.normal_map.normals.rows; ++y) {
    for (int x = 0; x < view.normal_map.normals.cols; ++x) {
      if (!view.normal_map.mask.at<uint8_t>(y, x)) continue;
      const cv::Vec3f n = view.normal_map.normals.at<cv::Vec3f>(y, x);
      const Eigen::Vector3d world = r.transpose() * Eigen::Vector3d(n[0], n[1], n[2]);
      ASSERT_NEAR(world.cwiseAbs().maxCoeff(), 1.0, 1e-5);
      ++checked;
    }
  }
  EXPECT_GT(checked, 2000);
}

TEST(Synthetic, CoarseMeshIsSmootherThanTruthButClose) {
  auto scene = Simulate(Small("bumpy"));
  ASSERT_TRUE(scene.ok());
  const auto eval = EvaluateMesh(scene->coarse, scene->truth, {});
  ASSERT_TRUE(eval.ok());
  // The relief is about 1% of the size; smoothing removes most of it but keeps the shell.
  EXPECT_GT(eval->rms_over_radius, 0.001);
  EXPECT_LT(eval->rms_over_radius, 0.02);
  EXPECT_EQ(scene->coarse.faces, scene->truth.faces);
}

TEST(Synthetic, OptionErrorsNameTheField) {
  SimulateOptions o;
  o.scene = "teapot";
  EXPECT_EQ(o.Check().message(),
            "scene: 'teapot' is neither one of cube, sphere, bumpy, vase nor a .ply/.obj mesh file");
  o = SimulateOptions();
  o.views = 0;
  EXPECT_EQ(o.Check().message(), "views: must be in [1, 1000], got 0");
  o = SimulateOptions();
  o.noise_deg = -1;
  EXPECT_EQ(o.Check().message(), "noise_deg: must be in [0, 90) degrees, got -1");
  o = SimulateOptions();
  o.scene = "/nonexistent/mesh.ply";
  EXPECT_EQ(Simulate(o).status().code(), StatusCode::kNotFound);
}

TEST(Synthetic, ViewCameraRoundTrip) {
  const fs::path dir = testing::MakeTempDir("synthetic");
  SimulateOptions o = Small("sphere");
  o.views = 1;
  o.init_rot_deg = 3;
  auto scene = Simulate(o);
  ASSERT_TRUE(scene.ok());
  ASSERT_TRUE(WriteSyntheticScene(*scene, o, dir).ok());
  const auto camera = ReadViewCamera(dir / "views" / ViewDirName(0) / "camera.json");
  ASSERT_TRUE(camera.ok()) << camera.status().ToString();
  ASSERT_TRUE(camera->cam_from_world_true.has_value());
  EXPECT_NEAR(RotationDifferenceDeg(camera->cam_from_world_true->rotation, camera->cam_from_world_init.rotation), 3.0,
              1e-6);
  EXPECT_EQ(camera->intrinsics.width, 160);
  const auto map = ReadNormalMap(dir / "views/000/normals.exr", dir / "views/000/mask.png");
  ASSERT_TRUE(map.ok());
  EXPECT_EQ(cv::countNonZero(map->mask), cv::countNonZero(scene->views[0].normal_map.mask));
}

}  // namespace
}  // namespace m23
