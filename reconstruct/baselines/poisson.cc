#include "reconstruct/baselines/poisson.h"

#include <open3d/geometry/KDTreeFlann.h>
#include <open3d/geometry/PointCloud.h>
#include <open3d/geometry/TriangleMesh.h>

#include <algorithm>
#include <chrono>
#include <cmath>

#include "core/logging.h"
#include "core/open3d_util.h"
#include "core/raycaster.h"

namespace m23 {

Status PoissonOptions::Check() const {
  if (iterations < 1) return InvalidInput("iterations: must be at least 1");
  if (depth != 0 && (depth < 4 || depth > 12)) return InvalidInput("depth: must be 0 (automatic) or in [4, 12]");
  if (!(trim_edges > 0)) return InvalidInput("trim_edges: must be > 0 mean edge lengths");
  if (!(scale >= 1)) return InvalidInput("scale: must be >= 1");
  if (!(samples_per_vertex >= 0)) return InvalidInput("samples_per_vertex: must be >= 0");
  if (threads < 1) return InvalidInput("threads: must be >= 1");
  return Status::Ok();
}

Json PoissonResult::ToJson() const {
  return {{"depths", depths},
          {"trimmed_vertices", trimmed_vertices},
          {"boundary_edges", boundary_edges},
          {"vertices", mesh.vertices.size()},
          {"faces", mesh.faces.size()},
          {"seconds", seconds}};
}

StatusOr<std::vector<Eigen::Vector3d>> TransferVertexNormals(const Mesh& from,
                                                             const std::vector<Eigen::Vector3d>& from_normals,
                                                             const Mesh& to) {
  if (from_normals.size() != from.vertices.size()) return InvalidInput("normal transfer: one normal per vertex needed");
  // The targets as the carrier mesh's vertex normals, interpolated by SurfaceNormalAt.
  Mesh carrier = from;
  carrier.normals = from_normals;
  M23_ASSIGN_OR_RETURN(auto caster, RayCaster::Create(carrier));
  const std::vector<ClosestPoint> closest = caster->ClosestPoints(to.vertices);
  std::vector<Eigen::Vector3d> out(to.vertices.size());
  for (size_t i = 0; i < closest.size(); ++i) {
    if (closest[i].triangle < 0) return Failed("normal transfer: no closest point for vertex " + std::to_string(i));
    out[i] = SurfaceNormalAt(carrier, closest[i].triangle, closest[i].barycentric);
  }
  return out;
}

namespace {

int DepthForCell(const Mesh& mesh, double scale, double cell) {
  Eigen::Vector3d lo, hi;
  BoundingBox(mesh, &lo, &hi);
  const double extent = (hi - lo).maxCoeff() * scale;
  return std::clamp(static_cast<int>(std::lround(std::log2(extent / cell))), 4, 12);
}

// Drops the vertices of `mesh` farther than `max_distance` from every point of `tree`, with their
// faces; then degenerate faces and unused vertices. Returns how many vertices were trimmed.
int Trim(const open3d::geometry::KDTreeFlann& tree, double max_distance, Mesh* mesh) {
  std::vector<char> keep(mesh->vertices.size(), 1);
  int trimmed = 0;
  std::vector<int> index(1);
  std::vector<double> distance2(1);
  for (size_t i = 0; i < mesh->vertices.size(); ++i) {
    if (tree.SearchKNN(mesh->vertices[i], 1, index, distance2) < 1 || distance2[0] > max_distance * max_distance) {
      keep[i] = 0;
      ++trimmed;
    }
  }
  std::vector<Eigen::Vector3i> faces;
  faces.reserve(mesh->faces.size());
  for (const auto& f : mesh->faces) {
    if (keep[f[0]] && keep[f[1]] && keep[f[2]]) faces.push_back(f);
  }
  mesh->faces = std::move(faces);
  RemoveDegenerateFaces(mesh);
  RemoveUnusedVertices(mesh);
  return trimmed;
}

}  // namespace

StatusOr<PoissonResult> IteratedPoisson(const Mesh& input, const std::vector<Eigen::Vector3d>& targets,
                                        const PoissonOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
  M23_RETURN_IF_ERROR(ValidateMesh(input, "poisson"));
  if (targets.size() != input.vertices.size()) {
    return InvalidInput("poisson: " + std::to_string(targets.size()) + " target normals for " +
                        std::to_string(input.vertices.size()) + " vertices");
  }
  InitOpen3dLogging();
  auto log = GetLogger("reconstruct");
  const auto start = std::chrono::steady_clock::now();
  PoissonResult result;
  Mesh current = input;
  std::vector<Eigen::Vector3d> current_targets = targets;
  for (int pass = 0; pass < options.iterations; ++pass) {
    const double edge = MeanEdgeLength(current);
    const int depth = options.depth > 0 ? options.depth : DepthForCell(current, options.scale, edge);
    open3d::geometry::PointCloud cloud;
    cloud.points_ = current.vertices;
    cloud.normals_ = current_targets;
    const int extra = static_cast<int>(std::lround(options.samples_per_vertex * current.vertices.size()));
    if (extra > 0) {
      Mesh carrier = current;
      carrier.normals = current_targets;
      const SurfaceSamples samples = SampleSurface(carrier, extra, 17 + pass);
      for (size_t s = 0; s < samples.points.size(); ++s) {
        cloud.points_.push_back(samples.points[s]);
        cloud.normals_.push_back(SurfaceNormalAt(carrier, samples.face[s], samples.barycentric[s]));
      }
    }
    auto [o3d_mesh, densities] = open3d::geometry::TriangleMesh::CreateFromPointCloudPoisson(
        cloud, static_cast<size_t>(depth), 0.0f, static_cast<float>(options.scale), false, options.threads);
    if (!o3d_mesh || o3d_mesh->triangles_.empty()) {
      return Failed("poisson: pass " + std::to_string(pass + 1) + " reconstructed no surface");
    }
    Mesh next = FromOpen3d(*o3d_mesh);
    next.normals.clear();
    next.colors.clear();
    open3d::geometry::KDTreeFlann tree(cloud);
    const int trimmed = Trim(tree, options.trim_edges * edge, &next);
    if (next.empty()) return Failed("poisson: pass " + std::to_string(pass + 1) + ": everything was trimmed");
    M23_ASSIGN_OR_RETURN(current_targets, TransferVertexNormals(current, current_targets, next));
    current = std::move(next);
    ComputeVertexNormals(&current);
    result.depths.push_back(depth);
    result.trimmed_vertices.push_back(trimmed);
    log->info("poisson: pass {}: depth {}, {} vertices, {} trimmed", pass + 1, depth, current.vertices.size(), trimmed);
  }
  result.boundary_edges = CountBoundaryEdges(current);
  result.mesh = std::move(current);
  result.target_normals = std::move(current_targets);
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace m23
