#include "reconstruct/subdivision.h"

#include <gtest/gtest.h>

#include <iostream>
#include <map>
#include <random>

#include "core/shapes.h"
#include "reconstruct/evaluation.h"
#include "reconstruct/merge.h"
#include "reconstruct/synthetic.h"

namespace m23 {
namespace {

double Area(const Mesh& mesh) {
  double a = 0;
  for (double f : FaceAreas(mesh)) a += f;
  return a;
}

// Every edge of a closed mesh is shared by exactly two faces, in opposite directions.
bool IsClosedManifold(const Mesh& mesh) {
  std::map<std::pair<int, int>, int> directed;
  for (const auto& f : mesh.faces)
    for (int k = 0; k < 3; ++k) ++directed[{f[k], f[(k + 1) % 3]}];
  for (const auto& [edge, count] : directed) {
    if (count != 1) return false;
    const auto it = directed.find({edge.second, edge.first});
    if (it == directed.end() || it->second != 1) return false;
  }
  return true;
}

TEST(Subdivision, RedGreenSplitsKeepTheSurfaceClosedAndOriented) {
  // One triangle with one, two and three edges split: 2, 3 and 4 faces, same area and normal.
  Mesh tri;
  tri.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  tri.faces = {{0, 1, 2}};
  const auto edges = UniqueEdges(tri);
  for (int marks = 1; marks <= 3; ++marks) {
    std::vector<bool> split(edges.size(), false);
    for (int k = 0; k < marks; ++k) split[k] = true;
    const Mesh out = SplitEdges(tri, edges, split);
    EXPECT_EQ(out.faces.size(), static_cast<size_t>(marks + 1));
    EXPECT_EQ(out.vertices.size(), static_cast<size_t>(3 + marks));
    EXPECT_NEAR(Area(out), 0.5, 1e-12);
    for (const Eigen::Vector3d& n : FaceNormals(out)) EXPECT_NEAR(n.z(), 1.0, 1e-12);
  }
  // A closed sphere with a random third of its edges split stays closed, oriented, same area.
  const Mesh sphere = MakeSphere(2);
  const auto sphere_edges = UniqueEdges(sphere);
  std::mt19937 rng(3);
  std::vector<bool> split(sphere_edges.size());
  for (size_t e = 0; e < split.size(); ++e) split[e] = rng() % 3 == 0;
  const Mesh out = SplitEdges(sphere, sphere_edges, split);
  EXPECT_TRUE(IsClosedManifold(out));
  EXPECT_NEAR(Area(out), Area(sphere), 1e-9 * Area(sphere));
  EXPECT_EQ(out.vertices.size(), sphere.vertices.size() + std::count(split.begin(), split.end(), true));
}

// Maps of a detailed relief on a much coarser mesh (the bumpy scene's ellipsoid as a level-3
// icosphere, under its level-6 relief): split where the maps are denser, the enhanced mesh
// carries more of the relief.
TEST(Subdivision, GivesTheDetailVerticesToLiveOn) {
  SimulateOptions o;
  o.scene = "bumpy";
  o.level = 6;
  o.views = 4;
  o.width = 320;
  o.height = 240;
  auto scene = Simulate(o);
  ASSERT_TRUE(scene.ok());
  Mesh coarse = MakeSphere(3);
  for (auto& v : coarse.vertices) v = v.cwiseProduct(Eigen::Vector3d(1.3, 0.9, 0.6));  // MakeBumpy's ellipsoid
  ComputeVertexNormals(&coarse);
  std::vector<ViewInput> views = ToViewInputs(*scene);
  ASSERT_TRUE(StartFromTruePoses(&views).ok());
  MergeOptions options;
  options.skip_alignment = true;
  options.passes = 1;
  double rms[2], normal[2];
  size_t vertices[2];
  for (int k = 0; k < 2; ++k) {
    options.subdivision.max_edge_px = k ? 3.0 : 0.0;
    auto merged = RunMergePipeline(coarse, views, options);
    ASSERT_TRUE(merged.ok()) << merged.status().ToString();
    auto e = EvaluateMesh(merged->mesh, scene->truth, {.samples = 50000});
    ASSERT_TRUE(e.ok());
    rms[k] = e->rms_over_radius;
    normal[k] = e->normal_mean_deg;
    vertices[k] = merged->mesh.vertices.size();
    std::cout << (k ? "subdivided" : "as it is") << ": " << vertices[k] << " vertices, rms " << rms[k]
              << " of the radius, normals " << normal[k] << " deg\n";
  }
  EXPECT_GT(vertices[1], 2 * vertices[0]);
  EXPECT_LT(normal[1], 0.8 * normal[0]);
  EXPECT_LT(rms[1], rms[0]);
}

TEST(Subdivision, BadOptions) {
  EXPECT_EQ(SubdivisionOptions{.max_edge_px = -1}.Check().message(), "max_edge_px: must be >= 0, got -1.0");
  EXPECT_EQ(SubdivisionOptions{.max_edge_px = 0.1}.Check().message(),
            "max_edge_px: must be 0 (off) or at least 0.5 pixels");
  EXPECT_EQ(SubdivisionOptions{.max_rounds = 0}.Check().message(), "max_subdivision_rounds: must be in [1, 8], got 0");
}

}  // namespace
}  // namespace m23
