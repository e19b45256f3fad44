#include "core/mesh.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <map>
#include <random>

#include "core/shapes.h"

namespace m23 {
namespace {

TEST(Mesh, BoundingSphereOfKnownPointSets) {
  // Cube corners: the sphere through all eight.
  std::vector<Eigen::Vector3d> corners;
  for (int i = 0; i < 8; ++i) corners.emplace_back(i & 1 ? 1 : -1, i & 2 ? 1 : -1, i & 4 ? 1 : -1);
  Sphere s = BoundingSphere(corners);
  EXPECT_NEAR(s.radius, std::sqrt(3.0), 1e-9);
  EXPECT_LT(s.center.norm(), 1e-9);
  // Random points in a ball of radius 2 plus two antipodal points at radius 3: radius 3.
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<Eigen::Vector3d> points = {{3, 0, 0}, {-3, 0, 0}};
  for (int i = 0; i < 20000; ++i) {
    Eigen::Vector3d p(u(rng), u(rng), u(rng));
    if (p.norm() <= 1) points.push_back(2 * p);
  }
  s = BoundingSphere(points);
  EXPECT_NEAR(s.radius, 3.0, 1e-9);
  for (const auto& p : points) EXPECT_LE((p - s.center).norm(), s.radius * (1 + 1e-9));
}

TEST(Mesh, SphereAndCubeAreClosedWithOutwardNormals) {
  for (const Mesh& mesh : {MakeSphere(3), MakeCube(4)}) {
    EXPECT_TRUE(ValidateMesh(mesh, "shape").ok());
    EXPECT_EQ(CountBoundaryEdges(mesh), 0);
    const auto normals = FaceNormals(mesh);
    for (size_t f = 0; f < mesh.faces.size(); ++f) {
      const Eigen::Vector3d centroid =
          (mesh.vertices[mesh.faces[f][0]] + mesh.vertices[mesh.faces[f][1]] + mesh.vertices[mesh.faces[f][2]]) / 3;
      ASSERT_GT(normals[f].dot(centroid), 0) << "face " << f << " points inward";
    }
  }
  EXPECT_NEAR(SurfaceArea(MakeCube(4)), 24.0, 1e-9);
  EXPECT_NEAR(SurfaceArea(MakeSphere(5)), 4 * M_PI, 4 * M_PI * 0.005);  // inscribed polyhedron
}

TEST(Mesh, SamplingIsUniformByArea) {
  const Mesh cube = MakeCube(2);  // 6 faces of area 4 each
  const SurfaceSamples s = SampleSurface(cube, 60000, 11);
  int on_top = 0;
  for (const auto& p : s.points) on_top += std::abs(p.y() - 1) < 1e-12;
  EXPECT_NEAR(on_top / 60000.0, 1.0 / 6, 0.01);  // 3.6 sigma of the binomial
  const SurfaceSamples again = SampleSurface(cube, 100, 11);
  EXPECT_EQ(again.points[7], s.points[7]);  // same seed, same samples
}

TEST(Mesh, ValidateNamesTheProblem) {
  Mesh mesh = MakeCube(1);
  mesh.faces[3][1] = 99;
  EXPECT_EQ(ValidateMesh(mesh, "cube.ply").message(), "cube.ply: face 3 refers to vertex 99 but there are 8 vertices");
  mesh = MakeCube(1);
  mesh.vertices[2].y() = std::nan("");
  EXPECT_EQ(ValidateMesh(mesh, "cube.ply").message(), "cube.ply: vertex 2 has a NaN or infinite coordinate");
  EXPECT_EQ(ValidateMesh(Mesh{}, "e.ply").message(), "e.ply: the mesh has no vertices");
}

TEST(Mesh, RemoveDegenerateAndUnused) {
  Mesh mesh = MakeCube(1);
  mesh.vertices.push_back({5, 5, 5});  // unused
  mesh.faces.push_back({0, 0, 1});     // repeated vertex
  mesh.faces.push_back({0, 1, 1});
  EXPECT_EQ(RemoveDegenerateFaces(&mesh), 2);
  EXPECT_EQ(RemoveUnusedVertices(&mesh), 1);
  EXPECT_EQ(mesh.vertices.size(), 8u);
  EXPECT_TRUE(ValidateMesh(mesh, "x").ok());
}

TEST(Mesh, AdjacentFacePairsOfAClosedMeshAndAnOpenOne) {
  const Mesh sphere = MakeSphere(2);
  const auto pairs = AdjacentFacePairs(sphere);
  EXPECT_EQ(pairs.size(), UniqueEdges(sphere).size());  // closed: every edge has two faces
  for (const auto& [f, g] : pairs) {
    int shared = 0;
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) shared += sphere.faces[f][a] == sphere.faces[g][b];
    EXPECT_EQ(shared, 2);
  }
  Mesh open = sphere;
  open.faces.pop_back();  // three edges lose a face
  EXPECT_EQ(AdjacentFacePairs(open).size(), pairs.size() - 3);
}

// UniqueEdges and AdjacentFacePairs against a plain std::map of every face edge, on a sphere
// with its faces shuffled, one face repeated (a non-manifold edge: three faces), one face that
// repeats a vertex and an unused vertex: the same edges in the same (sorted) order, and the same
// pairs.
TEST(Mesh, EdgesAndFacePairsMatchAPlainMap) {
  Mesh mesh = MakeSphere(3);
  std::mt19937 rng(5);
  std::shuffle(mesh.faces.begin(), mesh.faces.end(), rng);
  mesh.faces.push_back(mesh.faces[10]);
  mesh.faces.emplace_back(3, 3, 7);
  mesh.vertices.emplace_back(9, 9, 9);
  std::map<std::pair<int, int>, std::vector<int>> faces_of_edge;
  for (size_t f = 0; f < mesh.faces.size(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = mesh.faces[f][k], b = mesh.faces[f][(k + 1) % 3];
      faces_of_edge[{std::min(a, b), std::max(a, b)}].push_back(static_cast<int>(f));
    }
  std::vector<std::pair<int, int>> edges, pairs;
  for (const auto& [edge, faces] : faces_of_edge) {
    edges.push_back(edge);
    if (faces.size() == 2 && faces[0] != faces[1]) pairs.emplace_back(faces[0], faces[1]);
  }
  EXPECT_EQ(UniqueEdges(mesh), edges);
  EXPECT_EQ(AdjacentFacePairs(mesh), pairs);
  EXPECT_EQ(faces_of_edge.count({3, 3}), 1u);
}

TEST(Mesh, VertexNormalsFromFaceNormalsIsComputeVertexNormalsDefinition) {
  Mesh bumpy = MakeBumpy(2);
  ComputeVertexNormals(&bumpy);
  const auto from_faces = VertexNormalsFromFaceNormals(bumpy, FaceNormals(bumpy));
  for (size_t i = 0; i < bumpy.vertices.size(); ++i) EXPECT_LT((from_faces[i] - bumpy.normals[i]).norm(), 1e-12);
  // A face normal turned by 90 degrees turns its corners' normals toward it.
  std::vector<Eigen::Vector3d> turned = FaceNormals(bumpy);
  const Eigen::Vector3d n0 = bumpy.normals[bumpy.faces[0][0]];
  turned[0] = n0.unitOrthogonal();
  const auto changed = VertexNormalsFromFaceNormals(bumpy, turned);
  EXPECT_GT(changed[bumpy.faces[0][0]].dot(turned[0]), n0.dot(turned[0]) + 0.05);
}

// A mesh large enough for the per-face loops to run side by side gives what one loop gives.
TEST(Mesh, NormalsAndAreasOfALargeMeshAreTheOneLoopsToTheBit) {
  Mesh mesh = MakeBumpy(6);
  ASSERT_GT(mesh.faces.size(), 65536u);
  std::vector<Eigen::Vector3d> face_normals(mesh.faces.size()), sum(mesh.vertices.size(), Eigen::Vector3d::Zero());
  std::vector<double> areas(mesh.faces.size());
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    const auto& face = mesh.faces[f];
    const Eigen::Vector3d c =
        (mesh.vertices[face[1]] - mesh.vertices[face[0]]).cross(mesh.vertices[face[2]] - mesh.vertices[face[0]]);
    face_normals[f] = c.norm() > 0 ? Eigen::Vector3d(c / c.norm()) : Eigen::Vector3d::Zero();
    areas[f] = 0.5 * c.norm();
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d a = mesh.vertices[face[(k + 1) % 3]] - mesh.vertices[face[k]];
      const Eigen::Vector3d b = mesh.vertices[face[(k + 2) % 3]] - mesh.vertices[face[k]];
      sum[face[k]] += std::atan2(a.cross(b).norm(), a.dot(b)) * face_normals[f];
    }
  }
  for (auto& n : sum) n = n.norm() > 0 ? Eigen::Vector3d(n / n.norm()) : Eigen::Vector3d::UnitZ();
  EXPECT_EQ(FaceNormals(mesh), face_normals);
  EXPECT_EQ(FaceAreas(mesh), areas);
  EXPECT_EQ(VertexNormalsFromFaceNormals(mesh, face_normals), sum);
}

TEST(Mesh, FaceNormalsFollowTheirFaces) {
  Mesh mesh = MakeSphere(1);
  mesh.face_normals = FaceNormals(mesh);
  const Mesh finer = SubdivideMidpoint(mesh);
  ASSERT_EQ(finer.face_normals.size(), 4 * mesh.faces.size());
  for (size_t f = 0; f < mesh.faces.size(); ++f)
    for (int k = 0; k < 4; ++k) EXPECT_EQ(finer.face_normals[4 * f + k], mesh.face_normals[f]);
  Mesh degenerate = mesh;
  degenerate.faces[1] = {0, 0, 1};
  const Eigen::Vector3d kept = degenerate.face_normals[2];
  EXPECT_EQ(RemoveDegenerateFaces(&degenerate), 1);
  ASSERT_EQ(degenerate.face_normals.size(), degenerate.faces.size());
  EXPECT_EQ(degenerate.face_normals[1], kept);
}

TEST(Mesh, MidpointSubdivisionKeepsShapeAndQuadruplesFaces) {
  const Mesh cube = MakeCube(2);
  const Mesh fine = SubdivideMidpoint(cube);
  EXPECT_EQ(fine.faces.size(), 4 * cube.faces.size());
  EXPECT_NEAR(SurfaceArea(fine), SurfaceArea(cube), 1e-9);
  EXPECT_EQ(CountBoundaryEdges(fine), 0);
  EXPECT_NEAR(MeanEdgeLength(fine), 0.5 * MeanEdgeLength(cube), 1e-9);
}

TEST(Mesh, SimplifiedMeshKeepsTheShapeWithinItsFaceBudget) {
  const Mesh sphere = MakeSphere(5);  // 20480 faces on the unit sphere
  ASSERT_GT(sphere.faces.size(), 20000u);
  const Mesh small = SimplifiedMesh(sphere, 2000);
  EXPECT_LE(small.faces.size(), 2000u);
  EXPECT_GT(small.faces.size(), 1500u);
  ASSERT_TRUE(ValidateMesh(small, "simplified").ok());
  // Quadric collapse keeps the vertices on the surface: within 1 % of the radius.
  for (const Eigen::Vector3d& v : small.vertices) EXPECT_NEAR(v.norm(), 1.0, 0.01);
  EXPECT_NEAR(SurfaceArea(small), SurfaceArea(sphere), 0.02 * SurfaceArea(sphere));
  EXPECT_EQ(CountBoundaryEdges(small), 0);
  // Within the budget already: the mesh itself.
  EXPECT_EQ(SimplifiedMesh(sphere, 30000).faces.size(), sphere.faces.size());
}

TEST(Shapes, TheVaseCarriesItsLetteringAndKnurlsOnAClosedBodyOfRevolution) {
  const Mesh vase = MakeVase(6);
  ASSERT_TRUE(ValidateMesh(vase, "vase").ok());
  EXPECT_EQ(CountBoundaryEdges(vase), 0);
  EXPECT_EQ(vase.faces.size(), MakeSphere(6).faces.size());
  // Against the bare profile (VaseRadius): engraved up to 0.025 deep in the lettering's band,
  // +-0.010 in the knurled band, exact between the bands (flutes below, rings above).
  double deepest = 0, knurl_max = 0, knurl_min = 0, elsewhere = 0;
  for (const Eigen::Vector3d& v : vase.vertices) {
    const double h = v.y();
    const double d = std::hypot(v.x(), v.z()) - VaseRadius(h);
    if (h > -0.3 && h < 0.2) {
      deepest = std::min(deepest, d);
      EXPECT_LE(d, 1e-9);
    } else if (h > 0.38 && h < 0.56) {
      knurl_max = std::max(knurl_max, d);
      knurl_min = std::min(knurl_min, d);
    } else if (h > 0.2 && h < 0.38) {
      elsewhere = std::max(elsewhere, std::abs(d));
    }
  }
  EXPECT_LT(deepest, -0.02);
  EXPECT_GT(deepest, -0.0251);
  EXPECT_GT(knurl_max, 0.008);
  EXPECT_LT(knurl_max, 0.0101);
  EXPECT_LT(knurl_min, -0.008);
  EXPECT_LT(elsewhere, 1e-9);
  // The lettering covers a fair part of its band (two copies of ten characters), not all of it.
  int engraved = 0, in_band = 0;
  for (const Eigen::Vector3d& v : vase.vertices) {
    if (v.y() <= -0.3 || v.y() >= 0.2) continue;
    ++in_band;
    engraved += std::hypot(v.x(), v.z()) - VaseRadius(v.y()) < -0.004;
  }
  EXPECT_GT(engraved, in_band / 20);
  EXPECT_LT(engraved, in_band * 4 / 10);
}

}  // namespace
}  // namespace m23
