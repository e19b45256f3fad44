#include "reconstruct/subdivision.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <map>

#include "core/logging.h"

namespace m23 {

Status SubdivisionOptions::Check() const {
  M23_RETURN_IF_ERROR(CheckOptionFields(*this));
  if (max_edge_px > 0 && max_edge_px < 0.5) return InvalidInput("max_edge_px: must be 0 (off) or at least 0.5 pixels");
  return Status::Ok();
}

Json SubdivisionResult::ToJson() const {
  return {{"rounds", rounds},
          {"split_edges", split_edges},
          {"vertices", mesh.vertices.size()},
          {"faces", mesh.faces.size()}};
}

Mesh SplitEdges(const Mesh& mesh, const std::vector<std::pair<int, int>>& edges, const std::vector<bool>& split) {
  Mesh out;
  out.vertices = mesh.vertices;
  out.normals = mesh.normals;
  const bool normals = mesh.has_normals();
  std::map<std::pair<int, int>, int> midpoint;
  for (size_t e = 0; e < edges.size(); ++e) {
    if (!split[e]) continue;
    const auto [a, b] = edges[e];
    midpoint[edges[e]] = static_cast<int>(out.vertices.size());
    out.vertices.push_back(0.5 * (mesh.vertices[a] + mesh.vertices[b]));
    if (normals) out.normals.push_back((mesh.normals[a] + mesh.normals[b]).normalized());
  }
  auto mid = [&midpoint](int a, int b) {
    const auto it = midpoint.find({std::min(a, b), std::max(a, b)});
    return it == midpoint.end() ? -1 : it->second;
  };
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    const auto& face = mesh.faces[f];
    const size_t first_child = out.faces.size();
    std::array<int, 3> v = {face[0], face[1], face[2]};
    std::array<int, 3> m = {mid(v[0], v[1]), mid(v[1], v[2]), mid(v[2], v[0])};  // m[k] on edge (v[k], v[k+1])
    const int marks = (m[0] >= 0) + (m[1] >= 0) + (m[2] >= 0);
    // Rotate so that one mark is on edge 0, or two leave edge 2 unmarked.
    for (int r = 0; r < 3; ++r) {
      if ((marks == 1 && m[0] >= 0) || (marks == 2 && m[2] < 0) || marks == 0 || marks == 3) break;
      std::rotate(v.begin(), v.begin() + 1, v.end());
      std::rotate(m.begin(), m.begin() + 1, m.end());
    }
    switch (marks) {
      case 0: out.faces.push_back({v[0], v[1], v[2]}); break;
      case 1:
        out.faces.push_back({v[0], m[0], v[2]});
        out.faces.push_back({m[0], v[1], v[2]});
        break;
      case 2:
        out.faces.push_back({m[0], v[1], m[1]});
        out.faces.push_back({v[0], m[0], m[1]});
        out.faces.push_back({v[0], m[1], v[2]});
        break;
      default:
        out.faces.push_back({v[0], m[0], m[2]});
        out.faces.push_back({m[0], v[1], m[1]});
        out.faces.push_back({m[2], m[1], v[2]});
        out.faces.push_back({m[0], m[1], m[2]});
    }
    // Children keep their parent's face normal.
    if (mesh.has_face_normals())
      out.face_normals.insert(out.face_normals.end(), out.faces.size() - first_child, mesh.face_normals[f]);
  }
  return out;
}

StatusOr<SubdivisionResult> SubdivideForViews(const Mesh& input, const std::vector<AlignedView>& views,
                                              const BlendingOptions& blending, const SubdivisionOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
  SubdivisionResult result;
  result.mesh = input;
  if (!result.mesh.has_normals()) ComputeVertexNormals(&result.mesh);
  if (options.max_edge_px == 0) return result;
  for (int round = 0; round < options.max_rounds; ++round) {
    M23_ASSIGN_OR_RETURN(auto caster, RayCaster::Create(result.mesh));
    M23_ASSIGN_OR_RETURN(const auto samples, MapNormalsToVertices(*caster, views, blending));
    const std::vector<std::pair<int, int>> edges = UniqueEdges(result.mesh);
    std::vector<bool> split(edges.size(), false);
    for (size_t v = 0; v < views.size(); ++v) {
      // Pixels of the vertices this view sees (the blend's visibility), NaN elsewhere.
      std::vector<Eigen::Vector3d> in_cam(result.mesh.vertices.size());
      for (size_t i = 0; i < in_cam.size(); ++i) in_cam[i] = views[v].cam_from_world * result.mesh.vertices[i];
      const std::vector<Eigen::Vector2d> pixels = views[v].intrinsics.ProjectMany(in_cam);
      std::vector<bool> seen(in_cam.size(), false);
      for (size_t i = 0; i < samples.size(); ++i)
        for (const VertexSample& s : samples[i]) seen[i] = seen[i] || s.view == static_cast<int>(v);
      for (size_t e = 0; e < edges.size(); ++e) {
        const auto [a, b] = edges[e];
        if (!split[e] && seen[a] && seen[b] && (pixels[a] - pixels[b]).norm() > options.max_edge_px) split[e] = true;
      }
    }
    const int count = static_cast<int>(std::count(split.begin(), split.end(), true));
    if (count == 0) break;
    result.mesh = SplitEdges(result.mesh, edges, split);
    ComputeVertexNormals(&result.mesh);
    result.split_edges += count;
    ++result.rounds;
  }
  GetLogger("reconstruct")
      ->info("subdivision: {} edges split in {} rounds (longer than {} px in a view), {} vertices", result.split_edges,
             result.rounds, options.max_edge_px, result.mesh.vertices.size());
  return result;
}

}  // namespace m23
