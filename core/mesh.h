// The one triangle-mesh type of merge23d, and the geometry computed from it.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "core/status.h"

namespace m23 {

/// An indexed triangle mesh. Faces are counter-clockwise seen from outside (their normals point
/// out). `normals` and `colors` are either empty or hold one entry per vertex; `face_normals`
/// is either empty or holds one entry per face.
struct Mesh {
  std::vector<Eigen::Vector3d> vertices;
  std::vector<Eigen::Vector3i> faces;
  std::vector<Eigen::Vector3d> normals;  ///< Unit per-vertex normals, or empty.
  std::vector<Eigen::Vector3f> colors;   ///< Per-vertex RGB in [0, 1], or empty.
  /// Unit per-face normals that are data, not geometry (the blended normal maps' normal of each
  /// face, the enhancement's targets), or empty. Kept by the operations below that keep faces.
  std::vector<Eigen::Vector3d> face_normals;

  bool empty() const { return vertices.empty() || faces.empty(); }
  bool has_normals() const { return !normals.empty(); }
  bool has_face_normals() const { return !face_normals.empty(); }
};

/// Checks sizes, indices and finiteness: empty mesh, normals, colours or face normals of the wrong count,
/// a face index out of range, a NaN or infinite coordinate. `context` (a file name) leads the
/// message, e.g. "bunny.ply: face 12 refers to vertex 40000 but there are 35947 vertices".
Status ValidateMesh(const Mesh& mesh, const std::string& context);

/// How far a vertex may lie from the others, in mesh sizes (the median distance of the vertices
/// from their middle, the median of each coordinate). Beyond it the single-precision ray caster
/// (Embree) and Open3D lose all precision and assert: a stray vertex at 1e15 in a unit-sized scan.
inline constexpr double kMaxMeshScale = 1e6;

/// Checks that every vertex lies within kMaxMeshScale mesh sizes of the mesh's middle and that
/// most vertices do not coincide; the message names the vertex. For meshes from outside
/// (ReadMesh, RayCaster::Create call it); ValidateMesh checks only structure.
Status CheckMeshScale(const Mesh& mesh, const std::string& context);

/// Unit normal of each face (zero for a degenerate face).
std::vector<Eigen::Vector3d> FaceNormals(const Mesh& mesh);
/// Area of each face.
std::vector<double> FaceAreas(const Mesh& mesh);
double SurfaceArea(const Mesh& mesh);

/// Sets per-vertex normals to the angle-weighted mean of the incident face normals.
void ComputeVertexNormals(Mesh* mesh);
/// The same definition for given per-face normals (e.g. blended targets): per vertex the
/// angle-weighted mean of its faces' `face_normals`, normalised (+z where they cancel).
std::vector<Eigen::Vector3d> VertexNormalsFromFaceNormals(const Mesh& mesh,
                                                          const std::vector<Eigen::Vector3d>& face_normals);

/// Pairs of faces sharing an edge (edges of exactly two faces; boundary and non-manifold edges
/// give none), each pair once.
std::vector<std::pair<int, int>> AdjacentFacePairs(const Mesh& mesh);

/// Mean length of the mesh's edges (each undirected edge counted once).
double MeanEdgeLength(const Mesh& mesh);

/// Undirected edges, each once, as (smaller index, larger index), sorted.
std::vector<std::pair<int, int>> UniqueEdges(const Mesh& mesh);

/// For every vertex, the indices of its neighbours along edges.
std::vector<std::vector<int>> VertexNeighbors(const Mesh& mesh);

/// For every vertex, the faces around it.
std::vector<std::vector<int>> VertexFaces(const Mesh& mesh);

/// Removes faces whose area is below `min_area` (or that repeat a vertex), with their face
/// normals. Returns how many.
/// Query structures need this: Open3D 0.16 aborts on zero-area triangles.
int RemoveDegenerateFaces(Mesh* mesh, double min_area = 0.0);

/// Removes vertices no face uses, renumbering faces. Returns how many were removed.
int RemoveUnusedVertices(Mesh* mesh);

/// Number of edges used by only one face (0 for a closed mesh).
int CountBoundaryEdges(const Mesh& mesh);

/// Smallest sphere enclosing every vertex (Welzl's algorithm), as the paper's error unit.
struct Sphere {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  double radius = 0;
};
Sphere BoundingSphere(const std::vector<Eigen::Vector3d>& points);

/// Axis-aligned bounds of the vertices.
void BoundingBox(const Mesh& mesh, Eigen::Vector3d* min_corner, Eigen::Vector3d* max_corner);

/// Points sampled uniformly by area on the surface; `face` and `barycentric` (weights of the
/// face's 2nd and 3rd vertices) say where each came from. Deterministic for a given seed.
struct SurfaceSamples {
  std::vector<Eigen::Vector3d> points;
  std::vector<int> face;
  std::vector<Eigen::Vector2d> barycentric;
};
SurfaceSamples SampleSurface(const Mesh& mesh, int count, uint64_t seed);

/// Normal of the surface at a barycentric point: the interpolated vertex normal when the mesh
/// has normals, the face normal otherwise.
Eigen::Vector3d SurfaceNormalAt(const Mesh& mesh, int face, const Eigen::Vector2d& barycentric);

/// Loop-style midpoint subdivision (each triangle into four), no smoothing: keeps the shape.
/// Each new face inherits its parent's face normal.
Mesh SubdivideMidpoint(const Mesh& mesh);

/// A copy with at most `max_faces` faces, by quadric edge collapse (Open3D's
/// SimplifyQuadricDecimation; Garland and Heckbert 1997), for display: positions and faces only.
/// The mesh itself when it has no more faces than that.
Mesh SimplifiedMesh(const Mesh& mesh, int max_faces);

}  // namespace m23
