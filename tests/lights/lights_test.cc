#include "lights/lights.h"

#include <gtest/gtest.h>

#include <fstream>

#include "core/conventions.h"
#include "tests/testing/testing.h"

namespace m23 {
namespace {
namespace fs = std::filesystem;

void Write(const fs::path& path, const std::string& text) {
  std::ofstream(path) << text;
}

// A y-up, z-toward-viewer light in front of and above the object: toward the camera (z < 0) and
// up in the image (y < 0) in our frame.
TEST(PhotometricLights, CountedFileIsConvertedFromYUp) {
  const fs::path dir = testing::MakeTempDir("ps_lights");
  Write(dir / "lights.txt", "2\n0 0.6 0.8\n0.403259 0.480808 0.778592\n");
  auto set = ReadLightFile(dir / "lights.txt");
  ASSERT_TRUE(set.ok()) << set.status().ToString();
  ASSERT_EQ(set->size(), 2);
  EXPECT_NEAR((set->lights[0].direction - Eigen::Vector3d(0, -0.6, -0.8)).norm(), 0, 1e-12);
  const Eigen::Vector3d expected = FromYUpZTowardViewer(Eigen::Vector3d(0.403259, 0.480808, 0.778592).normalized());
  EXPECT_NEAR((set->lights[1].direction - expected).norm(), 0, 1e-12);
  EXPECT_NEAR(set->lights[1].direction.norm(), 1, 1e-12);
}

TEST(PhotometricLights, CountMismatchNamesFileAndCount) {
  const fs::path dir = testing::MakeTempDir("ps_lights");
  Write(dir / "lights.txt", "3\n0 0 1\n0 1 1\n");
  auto set = ReadLightFile(dir / "lights.txt");
  ASSERT_FALSE(set.ok());
  EXPECT_NE(set.status().message().find("lights.txt"), std::string::npos) << set.status().message();
  EXPECT_NE(set.status().message().find("announces 3 lights but 2 follow"), std::string::npos);
  Write(dir / "bad.txt", "2\n0 0 1\n0 one 1\n");
  auto bad = ReadLightFile(dir / "bad.txt");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("bad.txt:3"), std::string::npos) << bad.status().message();
}

TEST(PhotometricLights, RtiLpKeepsImageNamesAndConverts) {
  const fs::path dir = testing::MakeTempDir("ps_lights");
  Write(dir / "set.lp", "2\nimg_000.jpg 0.5 0.5 0.7071\nimg_001.jpg -0.5 0 0.866\n");
  auto set = ReadLightFile(dir / "set.lp");
  ASSERT_TRUE(set.ok()) << set.status().ToString();
  ASSERT_EQ(set->size(), 2);
  EXPECT_EQ(set->lights[1].image, "img_001.jpg");
  EXPECT_LT(set->lights[0].direction.y(), 0);
  EXPECT_LT(set->lights[0].direction.z(), 0);
}

TEST(PhotometricLights, DiligentReadsIntensitiesPerChannel) {
  const fs::path dir = testing::MakeTempDir("ps_lights");
  Write(dir / "light_directions.txt", "0 0 1\n0.5 0 0.866\n0 0.5 0.866\n");
  Write(dir / "light_intensities.txt", "1 1 1\n0.9 1.1 1.2\n2 2 2\n");
  auto set = ReadLightFile(dir / "light_directions.txt");
  ASSERT_TRUE(set.ok()) << set.status().ToString();
  ASSERT_EQ(set->size(), 3);
  EXPECT_DOUBLE_EQ(set->lights[1].intensity_rgb[2], 1.2);
  EXPECT_NEAR(set->lights[2].direction.y(), -0.5 / std::hypot(0.5, 0.866), 1e-12);
  Write(dir / "light_intensities.txt", "1 1 1\n");
  auto short_set = ReadLightFile(dir / "light_directions.txt");
  ASSERT_FALSE(short_set.ok());
  EXPECT_NE(short_set.status().message().find("1 intensities for 3 directions"), std::string::npos);
}

TEST(PhotometricLights, HugeComponentsStillGiveUnitDirections) {
  // A fuzz finding: components near 1e200 overflow |v|^2, and v / |v| was not a unit vector.
  const fs::path dir = testing::MakeTempDir("lights_huge") / "dili";
  fs::create_directories(dir);
  Write(dir / "light_directions.txt", "1e200 -2e200 3e200\n0 0 1e-300\n");
  Write(dir / "light_intensities.txt", "1 1 1\n1 1 1\n");
  auto set = ReadLightFile(dir / "light_directions.txt");
  EXPECT_FALSE(set.ok());  // the second is zero length
  EXPECT_NE(set.status().message().find("zero length"), std::string::npos) << set.status().message();
  Write(dir / "light_directions.txt", "1e200 -2e200 3e200\n0 0 1\n");
  set = ReadLightFile(dir / "light_directions.txt");
  ASSERT_TRUE(set.ok()) << set.status().message();
  EXPECT_NEAR(set->lights[0].direction.norm(), 1.0, 1e-12);
  EXPECT_NEAR(std::abs(set->lights[0].direction.z()), 3 / std::sqrt(14.0), 1e-12);
}

TEST(PhotometricLights, OurJsonRoundTripsWithoutConversion) {
  const fs::path dir = testing::MakeTempDir("ps_lights");
  LightSet set;
  Light a;
  a.direction = Eigen::Vector3d(0.3, -0.2, -1).normalized();
  a.intensity_rgb = Eigen::Vector3d(1, 0.9, 0.8);
  a.position = Eigen::Vector3d(0.1, -0.2, -0.3);
  set.lights = {a, a};
  ASSERT_TRUE(WriteLightsJson(dir / "lights.json", set).ok());
  auto read = ReadLightFile(dir / "lights.json");
  ASSERT_TRUE(read.ok()) << read.status().ToString();
  ASSERT_EQ(read->size(), 2);
  EXPECT_NEAR((read->lights[1].direction - a.direction).norm(), 0, 1e-12);
  EXPECT_NEAR((*read->lights[1].position - *a.position).norm(), 0, 1e-12);
  EXPECT_TRUE(read->HasPositions());
  Write(dir / "other.json", R"({"frame": "opengl", "lights": [{"direction": [0, 0, 1]}]})");
  auto other = ReadLightFile(dir / "other.json");
  ASSERT_FALSE(other.ok());
  EXPECT_NE(other.status().message().find("'frame'"), std::string::npos) << other.status().message();
}

}  // namespace
}  // namespace m23
