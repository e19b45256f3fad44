#include "core/mesh_io.h"

#include <open3d/geometry/TriangleMesh.h>
#include <open3d/io/TriangleMeshIO.h>
#include <open3d/utility/Logging.h>

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <mutex>
#include <sstream>

#include "core/file_names.h"
#include "core/file_util.h"
#include "core/internal/ply.h"
#include "core/logging.h"
#include "core/open3d_util.h"

namespace m23 {
namespace fs = std::filesystem;
namespace {

bool HasFaceNormals(const ply::Element& face) {
  int found = 0;
  for (const auto& p : face.properties) found += !p.is_list && (p.name == "nx" || p.name == "ny" || p.name == "nz");
  return found == 3;
}

template <typename T>
void Append(std::string* out, T value) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  out->append(bytes, sizeof(T));
}

// Binary little-endian PLY: x y z (double), nx ny nz (float), red green blue (uchar) when the
// mesh has colours; faces as vertex_indices (uchar count, int), with nx ny nz (float) when the
// mesh has face normals. Open3D 0.16 writes no face normals, hence this writer.
std::string EncodePly(const Mesh& mesh) {
  static_assert(std::endian::native == std::endian::little, "the PLY writer assumes a little-endian host");
  const bool colors = !mesh.colors.empty(), face_normals = mesh.has_face_normals();
  std::string out = "ply\nformat binary_little_endian 1.0\ncomment written by merge23d\n";
  out += "element vertex " + std::to_string(mesh.vertices.size()) + "\n";
  out += "property double x\nproperty double y\nproperty double z\n";
  out += "property float nx\nproperty float ny\nproperty float nz\n";
  if (colors) out += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  out += "element face " + std::to_string(mesh.faces.size()) + "\n";
  out += "property list uchar int vertex_indices\n";
  if (face_normals) out += "property float nx\nproperty float ny\nproperty float nz\n";
  out += "end_header\n";
  out.reserve(out.size() + mesh.vertices.size() * (36 + (colors ? 3 : 0)) +
              mesh.faces.size() * (13 + (face_normals ? 12 : 0)));
  for (size_t i = 0; i < mesh.vertices.size(); ++i) {
    for (int k = 0; k < 3; ++k) Append(&out, mesh.vertices[i][k]);
    for (int k = 0; k < 3; ++k) Append(&out, static_cast<float>(mesh.normals[i][k]));
    if (colors) {
      for (int k = 0; k < 3; ++k)
        Append(&out, static_cast<uint8_t>(std::lround(255 * std::clamp(mesh.colors[i][k], 0.f, 1.f))));
    }
  }
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    Append(&out, static_cast<uint8_t>(3));
    for (int k = 0; k < 3; ++k) Append(&out, static_cast<int32_t>(mesh.faces[f][k]));
    if (face_normals)
      for (int k = 0; k < 3; ++k) Append(&out, static_cast<float>(mesh.face_normals[f][k]));
  }
  return out;
}

StatusOr<Mesh> ReadPly(const fs::path& path) {
  M23_ASSIGN_OR_RETURN(const ply::Header header, ply::ReadHeader(path));
  const ply::Element* vertex = header.Find("vertex");
  if (!vertex) return InvalidInput(path.string() + ": PLY has no 'vertex' element");
  const ply::Element* face = header.Find("face");
  const ply::Element* strips = header.Find("tristrips");

  // Open3D trusts the face lists (a list of 2 makes it read out of bounds): check them first.
  M23_RETURN_IF_ERROR(ply::CheckFaceLists(path, header));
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
  } else if (face && HasFaceNormals(*face)) {
    M23_ASSIGN_OR_RETURN(const auto values, ply::ReadScalarProperties(path, header, "face", {"nx", "ny", "nz"}));
    if (values.size() != mesh.faces.size()) {
      return InvalidInput(path.string() + ": " + std::to_string(values.size()) + " face normals for " +
                          std::to_string(mesh.faces.size()) + " faces");
    }
    mesh.face_normals.reserve(values.size());
    for (const auto& v : values) mesh.face_normals.emplace_back(v[0], v[1], v[2]);
  }
  return mesh;
}

// Open3D reads OBJ through Assimp, which trusts the face indices (an index past the normals read
// out of bounds; found by tests/fuzz): every `f` vertex `v`, `v/vt`, `v//vn` or `v/vt/vn` is
// checked against what the lines before it defined (negative indices count back from there).
Status CheckObjFaces(const fs::path& path) {
  M23_ASSIGN_OR_RETURN(std::string text, ReadTextFile(path));
  // OBJ is text: a control character could make Assimp split lines where this does not (a NUL
  // hid a face line from the check; found by tests/fuzz). A lone CR ends a line for both.
  if (const size_t at = FindControlCharacter(text, "\t\n\r"); at != std::string::npos) {
    return InvalidInput(path.string() + ": byte " + std::to_string(at) + " is a control character (" +
                        std::to_string(static_cast<unsigned char>(text[at])) + "): not an OBJ text file");
  }
  std::replace(text.begin(), text.end(), '\r', '\n');
  std::istringstream in(text);
  int64_t counts[3] = {0, 0, 0};  // v, vt, vn so far
  std::string line;
  for (int64_t number = 1; std::getline(in, line); ++number) {
    std::istringstream words(line);
    std::string keyword;
    words >> keyword;
    // Assimp picks a statement by its first letters ("f1 3//1" is a face to it; found by
    // tests/fuzz): statements that start like a vertex or a face must be exactly one.
    const char first = keyword.empty() ? ' ' : keyword[0];
    if ((first == 'f' || first == 'l' || first == 'p' || first == 'v') && keyword != "f" && keyword != "l" &&
        keyword != "p" && keyword != "v" && keyword != "vt" && keyword != "vn" && keyword != "vp") {
      return InvalidInput(path.string() + ": line " + std::to_string(number) + ": unknown statement '" + keyword +
                          "' (expected v, vt, vn, vp, f, l or p)");
    }
    if (keyword == "v") ++counts[0];
    if (keyword == "vt") ++counts[1];
    if (keyword == "vn") ++counts[2];
    if (keyword != "f" && keyword != "l" && keyword != "p") continue;
    const std::string where = path.string() + ": line " + std::to_string(number) + ": ";
    int corners = 0;
    for (std::string corner; words >> corner; ++corners) {
      // Only v, v/vt, v//vn and v/vt/vn ("1//1/1" and "3/" made Assimp read out of bounds; fuzz).
      const auto slashes = std::count(corner.begin(), corner.end(), '/');
      if (slashes > 2 || corner.back() == '/') {
        return InvalidInput(where + "'" + corner + "' is not v, v/vt, v//vn or v/vt/vn");
      }
      size_t start = 0;
      for (int kind = 0; kind < 3 && start <= corner.size(); ++kind) {
        const size_t slash = std::min(corner.find('/', start), corner.size());
        const std::string text = corner.substr(start, slash - start);
        start = slash + 1;
        if (text.empty() && kind > 0) continue;  // v//vn, or no texture coordinate
        char* end = nullptr;
        errno = 0;
        const long long index = std::strtoll(text.c_str(), &end, 10);
        const int64_t resolved = index < 0 ? counts[kind] + index + 1 : index;
        if (text.empty() || *end != '\0' || errno != 0 || index == 0 || resolved < 1 || resolved > counts[kind]) {
          static const char* kKinds[] = {"vertex", "texture coordinate", "normal"};
          return InvalidInput(where + "'" + corner + "' refers to " + kKinds[kind] + " '" + text + "' but " +
                              std::to_string(counts[kind]) + " are defined before it");
        }
        if (slash == corner.size()) break;
      }
    }
    if (keyword == "f" && corners < 3) {
      return InvalidInput(where + "a face of " + std::to_string(corners) + " vertices (at least 3)");
    }
  }
  return Status::Ok();
}

StatusOr<Mesh> ReadObj(const fs::path& path) {
  M23_RETURN_IF_ERROR(CheckObjFaces(path));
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
  M23_RETURN_IF_ERROR(CheckExists(path));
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
  M23_RETURN_IF_ERROR(CheckMeshScale(*mesh, path.string()));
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
  if (!mesh.has_normals()) {
    Mesh with_normals = mesh;
    ComputeVertexNormals(&with_normals);
    return WriteFileAtomic(path, EncodePly(with_normals));
  }
  return WriteFileAtomic(path, EncodePly(mesh));
}

}  // namespace m23
