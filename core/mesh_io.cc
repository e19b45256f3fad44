#include "core/mesh_io.h"

#include <open3d/geometry/TriangleMesh.h>
#include <open3d/io/TriangleMeshIO.h>
#include <open3d/utility/Logging.h>

#include <algorithm>
#include <mutex>

#include "core/file_util.h"
#include "core/logging.h"
#include "core/open3d_util.h"
#include "core/ply.h"

namespace m23 {
namespace fs = std::filesystem;
namespace {

std::string LowerExtension(const fs::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return ext;
}

StatusOr<Mesh> ReadPly(const fs::path& path) {
  M23_ASSIGN_OR_RETURN(const ply::Header header, ply::ReadHeader(path));
  const ply::Element* vertex = header.Find("vertex");
  if (!vertex) return InvalidInput(path.string() + ": PLY has no 'vertex' element");
  const ply::Element* face = header.Find("face");
  const ply::Element* strips = header.Find("tristrips");

  open3d::geometry::TriangleMesh o3d_mesh;
  if (!open3d::io::ReadTriangleMesh(path.string(), o3d_mesh)) {
    // Open3D only says that it failed; our own walk of the body says where.
    M23_RETURN_IF_ERROR(ply::CheckBody(path, header));
    return InvalidInput(path.string() + ": Open3D's PLY reader rejected the file");
  }
  Mesh mesh = FromOpen3d(o3d_mesh);
  if (static_cast<int64_t>(mesh.vertices.size()) != vertex->count) {
    return InvalidInput(path.string() + ": header declares " + std::to_string(vertex->count) + " vertices but " +
                        std::to_string(mesh.vertices.size()) + " were read");
  }
  if (face && face->count > 0 && mesh.faces.empty()) {
    return InvalidInput(path.string() + ": header declares " + std::to_string(face->count) +
                        " faces but none could be read");
  }
  if (strips) {
    M23_ASSIGN_OR_RETURN(auto triangles, ply::ReadTristrips(path, header));
    mesh.faces.insert(mesh.faces.end(), triangles.begin(), triangles.end());
  }
  return mesh;
}

StatusOr<Mesh> ReadObj(const fs::path& path) {
  open3d::geometry::TriangleMesh o3d_mesh;
  if (!open3d::io::ReadTriangleMesh(path.string(), o3d_mesh)) {
    return InvalidInput(path.string() + ": not a readable OBJ file");
  }
  Mesh mesh = FromOpen3d(o3d_mesh);
  // Open3D's OBJ reader duplicates nothing but may hand back normals of the wrong count when
  // the file's normals are indexed apart from its positions; keep them only when they match.
  if (mesh.normals.size() != mesh.vertices.size()) mesh.normals.clear();
  if (mesh.colors.size() != mesh.vertices.size()) mesh.colors.clear();
  return mesh;
}

}  // namespace

StatusOr<Mesh> ReadMesh(const fs::path& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) return NotFound(path.string() + ": no such file");
  if (!fs::is_regular_file(path, ec)) return InvalidInput(path.string() + ": not a regular file");
  if (fs::file_size(path, ec) == 0) return InvalidInput(path.string() + ": the file is empty");
  InitOpen3dLogging();
  const std::string ext = LowerExtension(path);
  StatusOr<Mesh> mesh = InvalidInput(path.string() + ": unknown mesh format '" + ext + "' (expected .ply or .obj)");
  if (ext == ".ply")
    mesh = ReadPly(path);
  else if (ext == ".obj")
    mesh = ReadObj(path);
  if (!mesh.ok()) return mesh;
  M23_RETURN_IF_ERROR(ValidateMesh(*mesh, path.string()));
  for (auto& n : mesh->normals) {
    const double len = n.norm();
    if (len > 0) n /= len;
  }
  GetLogger("core")->debug("read {}: {} vertices, {} faces{}", path.string(), mesh->vertices.size(), mesh->faces.size(),
                           mesh->has_normals() ? ", normals" : "");
  return mesh;
}

Status WriteMeshPly(const fs::path& path, const Mesh& mesh) {
  M23_RETURN_IF_ERROR(ValidateMesh(mesh, path.string()));
  InitOpen3dLogging();
  Mesh with_normals = mesh;
  if (!with_normals.has_normals()) ComputeVertexNormals(&with_normals);
  const open3d::geometry::TriangleMesh o3d_mesh = ToOpen3d(with_normals);
  return WriteAtomically(path, [&](const fs::path& temp) -> Status {
    if (!open3d::io::WriteTriangleMesh(temp.string(), o3d_mesh, /*write_ascii=*/false, /*compressed=*/false,
                                       /*write_vertex_normals=*/true, /*write_vertex_colors=*/!mesh.colors.empty(),
                                       /*write_triangle_uvs=*/false, /*print_progress=*/false)) {
      return IoError(path.string() + ": writing the PLY failed");
    }
    return Status::Ok();
  });
}

}  // namespace m23
