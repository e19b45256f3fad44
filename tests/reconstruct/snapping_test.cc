#include "reconstruct/snapping.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <iostream>

#include "reconstruct/merge.h"
#include "reconstruct/synthetic.h"

namespace m23 {
namespace {

// Four flat-shaded views of a cube (level 3 unless told) at 320x240.
StatusOr<SyntheticScene> CubeScene(double noise_deg, int level = 3) {
  SimulateOptions o;
  o.scene = "cube";
  o.level = level;
  o.views = 4;
  o.width = 320;
  o.height = 240;
  o.noise_deg = noise_deg;
  return Simulate(o);
}

// The cube's vertices shuffled off its surface by 0.1 edge lengths (a deterministic pattern).
Mesh ShuffledCube(const SyntheticScene& scene) {
  Mesh start = scene.truth;
  const double edge = MeanEdgeLength(start);
  for (size_t i = 0; i < start.vertices.size(); ++i)
    start.vertices[i] += 0.1 * edge * Eigen::Vector3d(std::sin(3.0 * i), std::cos(5.0 * i), std::sin(7.0 * i));
  return start;
}

// The cube's edge vertices pushed off the edges within their tangent planes: snapping against
// flat maps of the true cube brings them back, because only there do the pixels on either side
// of the vertex's faces agree with those faces' normals.
TEST(Snapping, BringsVerticesBackOntoTheMapsCreases) {
  auto scene = CubeScene(0.5);
  ASSERT_TRUE(scene.ok()) << scene.status().ToString();
  const Mesh& truth = scene->truth;
  const std::vector<AlignedView> views = ToAlignedViews(*scene);
  double half = 0;
  for (const auto& v : truth.vertices) half = std::max(half, v.cwiseAbs().maxCoeff());
  const double edge = MeanEdgeLength(truth);
  // Vertices on an edge of the cube (two coordinates at +-half), not at a corner.
  Mesh moved = truth;
  ComputeVertexNormals(&moved);
  std::vector<int> on_edge;
  std::vector<Eigen::Vector3d> along;  // the edge's direction at each
  for (size_t i = 0; i < truth.vertices.size(); ++i) {
    int at = 0, free_axis = -1;
    for (int k = 0; k < 3; ++k) {
      if (std::abs(std::abs(truth.vertices[i][k]) - half) < 1e-9)
        ++at;
      else
        free_axis = k;
    }
    if (at != 2) continue;
    on_edge.push_back(static_cast<int>(i));
    along.push_back(Eigen::Vector3d::Unit(free_axis));
  }
  ASSERT_GT(on_edge.size(), 50u);
  // Off the edge by 0.25 edge lengths, across it, within the vertex's tangent plane.
  auto distance_to_edge = [&](const Mesh& m) {
    double sum = 0;
    for (size_t k = 0; k < on_edge.size(); ++k) {
      const Eigen::Vector3d d = m.vertices[on_edge[k]] - truth.vertices[on_edge[k]];
      sum += (d - d.dot(along[k]) * along[k]).norm();
    }
    return sum / static_cast<double>(on_edge.size()) / edge;
  };
  for (size_t k = 0; k < on_edge.size(); ++k) {
    const int i = on_edge[k];
    const Eigen::Vector3d across = moved.normals[i].cross(along[k]).normalized();
    moved.vertices[i] += 0.25 * edge * (k % 2 ? across : Eigen::Vector3d(-across));
  }
  moved.normals.clear();
  const double before = distance_to_edge(moved);
  // Each snap moves within the tangent plane of the moved vertex's own normal, which leans off
  // the way back; later snaps keep what the first gave.
  std::vector<double> after;
  for (int round = 0; round < 3; ++round) {
    const auto result = SnapToMaps(&moved, views, BlendingOptions{}, SnappingOptions{});
    ASSERT_TRUE(result.ok()) << result.status().ToString();
    EXPECT_LE(result->energy_after, result->energy_before);
    after.push_back(distance_to_edge(moved));
  }
  std::cout << "edge vertices off the cube's edges: " << before << " -> " << after[0] << ", " << after[1] << ", "
            << after[2] << " edge lengths after 1, 2, 3 snaps\n";
  EXPECT_NEAR(before, 0.25, 1e-9);
  EXPECT_LT(after[0], 0.5 * before);
  EXPECT_LT(after[2], after[0] * 1.05);
  // What is left, split along each vertex's current normal and within its tangent plane.
  double along_normal = 0, in_plane = 0;
  for (size_t k = 0; k < on_edge.size(); ++k) {
    Eigen::Vector3d d = moved.vertices[on_edge[k]] - truth.vertices[on_edge[k]];
    d -= d.dot(along[k]) * along[k];
    const Eigen::Vector3d& n = moved.normals[on_edge[k]];
    along_normal += std::abs(d.dot(n));
    in_plane += (d - d.dot(n) * n).norm();
  }
  along_normal /= on_edge.size() * edge;
  in_plane /= on_edge.size() * edge;
  std::cout << "left: " << along_normal << " along the normals, " << in_plane << " within the tangent planes\n";
  // Within the tangent plane about a pixel is left (an edge is 25 pixels here: 0.04 edge is a
  // pixel, and the energy counts whole pixels); along the normal the enhancement steps between
  // snaps are what moves vertices.
  EXPECT_LT(in_plane * 25, 2.0);
  ASSERT_EQ(moved.normals.size(), moved.vertices.size());
}

// On a flat region no position is better than another: nothing moves far.
TEST(Snapping, LeavesFlatFacesAlone) {
  auto scene = CubeScene(0);
  ASSERT_TRUE(scene.ok());
  const std::vector<AlignedView> views = ToAlignedViews(*scene);
  Mesh mesh = scene->truth;
  const auto result = SnapToMaps(&mesh, views, BlendingOptions{}, SnappingOptions{});
  ASSERT_TRUE(result.ok());
  double worst = 0;
  for (size_t i = 0; i < mesh.vertices.size(); ++i) {
    const double d = (mesh.vertices[i] - scene->truth.vertices[i]).norm();
    worst = std::max(worst, d);
  }
  EXPECT_LT(worst, 0.05 * MeanEdgeLength(scene->truth));
  EXPECT_LE(result->energy_after, result->energy_before);
}

// The connectivity kept between snaps gives the snap made without it; a topology made for other
// faces is made again, not used.
TEST(Snapping, AKeptTopologyGivesTheSameSnapAndFollowsTheFaces) {
  auto scene = CubeScene(0.5);
  ASSERT_TRUE(scene.ok()) << scene.status().ToString();
  const std::vector<AlignedView> views = ToAlignedViews(*scene);
  const Mesh start = ShuffledCube(*scene);
  Mesh fresh = start, kept = start;
  SnappingTopology topology;
  for (int round = 0; round < 2; ++round) {
    const auto a = SnapToMaps(&fresh, views, BlendingOptions{}, SnappingOptions{});
    const auto b = SnapToMaps(&kept, views, BlendingOptions{}, SnappingOptions{}, &topology);
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_GT(a->moved_vertices, 10);
    EXPECT_EQ(a->moved_vertices, b->moved_vertices);
    EXPECT_DOUBLE_EQ(a->energy_after, b->energy_after);
  }
  EXPECT_EQ(topology.faces, start.faces);
  double worst = 0;
  for (size_t i = 0; i < fresh.vertices.size(); ++i)
    worst = std::max(worst, (fresh.vertices[i] - kept.vertices[i]).norm());
  EXPECT_EQ(worst, 0.0);
  // Other faces (a coarser cube's): the kept topology is made again for them.
  auto coarser = CubeScene(0.5, 2);
  ASSERT_TRUE(coarser.ok());
  const std::vector<AlignedView> coarse_views = ToAlignedViews(*coarser);
  Mesh c_fresh = coarser->truth, c_kept = coarser->truth;
  const auto a = SnapToMaps(&c_fresh, coarse_views, BlendingOptions{}, SnappingOptions{});
  const auto b = SnapToMaps(&c_kept, coarse_views, BlendingOptions{}, SnappingOptions{}, &topology);
  ASSERT_TRUE(a.ok() && b.ok()) << b.status().ToString();
  EXPECT_EQ(topology.faces, coarser->truth.faces);
  EXPECT_EQ(topology.vertex_faces.size(), coarser->truth.vertices.size());
  EXPECT_EQ(a->considered_vertices, b->considered_vertices);
  EXPECT_DOUBLE_EQ(a->energy_after, b->energy_after);
}

// The snapping leaves out the pixels near the render's depth steps by its own margin, whatever the
// blend's: a blend margin of 0 or 6 snaps the same, a snapping margin of 0 does not (it takes the
// outline's pixels, where the map may show the face across a crease).
TEST(Snapping, ItsOwnMarginNotTheBlendsLeavesOutTheOutline) {
  auto scene = CubeScene(0.5);
  ASSERT_TRUE(scene.ok()) << scene.status().ToString();
  const std::vector<AlignedView> views = ToAlignedViews(*scene);
  const Mesh start = ShuffledCube(*scene);
  const double edge = MeanEdgeLength(start);
  BlendingOptions none, wide;
  none.occlusion_margin_px = 0;
  wide.occlusion_margin_px = 6;
  SnappingOptions own_none;
  own_none.occlusion_margin_px = 0;
  EXPECT_EQ(SnappingOptions{}.occlusion_margin_px, 2.0);
  EXPECT_EQ(BlendingOptions{}.occlusion_margin_px, 0.0);
  Mesh a = start, b = start, c = start;
  const auto ra = SnapToMaps(&a, views, none, SnappingOptions{});
  const auto rb = SnapToMaps(&b, views, wide, SnappingOptions{});
  const auto rc = SnapToMaps(&c, views, none, own_none);
  ASSERT_TRUE(ra.ok() && rb.ok() && rc.ok());
  EXPECT_GT(ra->moved_vertices, 10);
  EXPECT_EQ(ra->considered_vertices, rb->considered_vertices);
  EXPECT_DOUBLE_EQ(ra->energy_before, rb->energy_before);
  EXPECT_DOUBLE_EQ(ra->energy_after, rb->energy_after);
  double same = 0, differs = 0;
  for (size_t i = 0; i < a.vertices.size(); ++i) {
    same = std::max(same, (a.vertices[i] - b.vertices[i]).norm());
    differs = std::max(differs, (a.vertices[i] - c.vertices[i]).norm());
  }
  EXPECT_EQ(same, 0.0);
  // Without its margin the outline's pixels count: another energy to start from, other moves.
  EXPECT_GT(std::abs(rc->energy_before - ra->energy_before), 0.01 * ra->energy_before);
  EXPECT_GT(differs, 0.01 * edge);
}

// Views past the 64 that a face's view mask holds are read as the first ones are: 68 views, the
// cube's four seventeen times over, make every vertex's energy seventeen times the four views'
// (its pixels and its proximity term alike), so the same vertices move the same way.
TEST(Snapping, ViewsPastTheMaskCountAsTheFirstOnes) {
  auto scene = CubeScene(0.5);
  ASSERT_TRUE(scene.ok());
  const std::vector<AlignedView> four = ToAlignedViews(*scene);
  std::vector<AlignedView> many;
  for (int copy = 0; copy < 17; ++copy) many.insert(many.end(), four.begin(), four.end());
  ASSERT_EQ(many.size(), 68u);
  Mesh start = scene->truth;
  const double edge = MeanEdgeLength(start);
  for (size_t i = 0; i < start.vertices.size(); ++i)
    start.vertices[i] += 0.1 * edge * Eigen::Vector3d(std::sin(3.0 * i), std::cos(5.0 * i), std::sin(7.0 * i));
  Mesh a = start, b = start;
  const auto by_four = SnapToMaps(&a, four, BlendingOptions{}, SnappingOptions{});
  const auto by_many = SnapToMaps(&b, many, BlendingOptions{}, SnappingOptions{});
  ASSERT_TRUE(by_four.ok() && by_many.ok());
  EXPECT_GT(by_four->moved_vertices, 10);
  EXPECT_EQ(by_four->considered_vertices, by_many->considered_vertices);
  EXPECT_EQ(by_four->moved_vertices, by_many->moved_vertices);
  EXPECT_NEAR(by_many->energy_before / by_four->energy_before, 17.0, 1e-9);
  EXPECT_NEAR(by_many->energy_after / by_four->energy_after, 17.0, 1e-9);
  double worst = 0;
  for (size_t i = 0; i < a.vertices.size(); ++i) worst = std::max(worst, (a.vertices[i] - b.vertices[i]).norm());
  EXPECT_LT(worst, 1e-9 * edge);
}

TEST(Snapping, BadOptions) {
  EXPECT_EQ(SnappingOptions{.step_edges = 0}.Check().message(), "step_edges: must be > 0, got 0.0");
  EXPECT_EQ(SnappingOptions{.min_step_edges = 1}.Check().message(), "min_step_edges: must be at most step_edges");
  EXPECT_EQ(SnappingOptions{.sigma_deg = 90}.Check().message(), "sigma_deg: must be in (0, 90), got 90.0");
}

}  // namespace
}  // namespace m23
