#include "core/open3d_util.h"

#include <open3d/utility/Logging.h>

#include <limits>
#include <mutex>

namespace m23 {

void InitOpen3dLogging() {
  static std::once_flag once;
  std::call_once(once, [] { open3d::utility::SetVerbosityLevel(open3d::utility::VerbosityLevel::Error); });
}

open3d::geometry::TriangleMesh ToOpen3d(const Mesh& mesh) {
  open3d::geometry::TriangleMesh out;
  out.vertices_ = mesh.vertices;
  out.triangles_ = mesh.faces;
  out.vertex_normals_ = mesh.normals;
  out.vertex_colors_.reserve(mesh.colors.size());
  for (const auto& c : mesh.colors) out.vertex_colors_.push_back(c.cast<double>());
  return out;
}

Mesh SimplifiedMesh(const Mesh& mesh, int max_faces) {
  if (static_cast<int>(mesh.faces.size()) <= max_faces) return mesh;
  InitOpen3dLogging();
  Mesh plain;
  plain.vertices = mesh.vertices;
  plain.faces = mesh.faces;
  const auto simplified =
      ToOpen3d(plain).SimplifyQuadricDecimation(max_faces, std::numeric_limits<double>::infinity(), 1.0);
  Mesh out = FromOpen3d(*simplified);
  out.normals.clear();
  out.colors.clear();
  RemoveUnusedVertices(&out);
  return out;
}

Mesh FromOpen3d(const open3d::geometry::TriangleMesh& mesh) {
  Mesh out;
  out.vertices = mesh.vertices_;
  out.faces = mesh.triangles_;
  out.normals = mesh.vertex_normals_;
  out.colors.reserve(mesh.vertex_colors_.size());
  for (const auto& c : mesh.vertex_colors_) out.colors.push_back(c.cast<float>());
  return out;
}

}  // namespace m23
