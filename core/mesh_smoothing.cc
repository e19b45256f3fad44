#include "core/mesh_smoothing.h"

#include <cmath>
#include <opencv2/core/utility.hpp>

#include "core/logging.h"

namespace m23 {

Status MeshSmoothingOptions::Check() const {
  if (!(std::isfinite(sigma) && sigma > 0)) {
    return InvalidInput("sigma: must be a positive width in mesh units, got " + std::to_string(sigma));
  }
  return Status::Ok();
}

namespace {

// trimesh2's polynomial approximation of exp(-d2 / 2) that reaches zero at d = 2.5 sigma.
double Weight(double d2_over_sigma2) {
  if (d2_over_sigma2 >= 6.25) return 0;
  return 1 - d2_over_sigma2 * (0.32 - d2_over_sigma2 * 0.0256);
}

// The per-vertex filter shared by the normals, positions and displacements.
class VertexFilter {
 public:
  VertexFilter(const Mesh& mesh, const std::vector<std::vector<int>>& neighbors, const std::vector<double>& areas,
               double sigma)
      : mesh_(mesh), neighbors_(neighbors), areas_(areas), inv_sigma2_(1.0 / (sigma * sigma)) {}

  // Filters `field` with weights from the normals `normals`; parallel over vertices.
  std::vector<Eigen::Vector3d> Apply(const std::vector<Eigen::Vector3d>& field,
                                     const std::vector<Eigen::Vector3d>& normals) const {
    const int n = static_cast<int>(field.size());
    std::vector<Eigen::Vector3d> out(n);
    cv::parallel_for_(cv::Range(0, n), [&](const cv::Range& range) {
      std::vector<unsigned> flags(n, 0);
      unsigned flag = 0;
      std::vector<int> stack;
      for (int v = range.start; v < range.end; ++v) out[v] = FilterOne(v, field, normals, flags, ++flag, stack);
    });
    return out;
  }

 private:
  Eigen::Vector3d FilterOne(int v, const std::vector<Eigen::Vector3d>& field,
                            const std::vector<Eigen::Vector3d>& normals, std::vector<unsigned>& flags, unsigned flag,
                            std::vector<int>& stack) const {
    if (neighbors_[v].empty()) return field[v];
    Eigen::Vector3d sum = areas_[v] * field[v];
    double sum_w = areas_[v];
    const Eigen::Vector3d& nv = normals[v];
    flags[v] = flag;
    stack.assign(neighbors_[v].begin(), neighbors_[v].end());
    while (!stack.empty()) {
      const int u = stack.back();
      stack.pop_back();
      if (flags[u] == flag) continue;
      flags[u] = flag;
      const double facing = nv.dot(normals[u]);
      if (facing <= 0) continue;
      double w = Weight((mesh_.vertices[u] - mesh_.vertices[v]).squaredNorm() * inv_sigma2_);
      if (w == 0) continue;
      w *= facing * areas_[u];
      sum += w * field[u];
      sum_w += w;
      for (int next : neighbors_[u])
        if (flags[next] != flag) stack.push_back(next);
    }
    return sum_w != 0 ? Eigen::Vector3d(sum / sum_w) : field[v];
  }

  const Mesh& mesh_;
  const std::vector<std::vector<int>>& neighbors_;
  const std::vector<double>& areas_;
  double inv_sigma2_;
};

}  // namespace

Status SmoothMesh(const MeshSmoothingOptions& options, Mesh* mesh) {
  M23_RETURN_IF_ERROR(options.Check());
  M23_RETURN_IF_ERROR(ValidateMesh(*mesh, "smoothing"));
  const bool had_normals = mesh->has_normals();
  const int nv = static_cast<int>(mesh->vertices.size());

  // Vertex areas: a third of each incident face (trimesh2 uses Voronoi corner areas; the
  // barycentric split differs only on badly shaped triangles).
  const std::vector<double> face_areas = FaceAreas(*mesh);
  std::vector<double> areas(nv, 0.0);
  for (size_t f = 0; f < mesh->faces.size(); ++f)
    for (int k = 0; k < 3; ++k) areas[mesh->faces[f][k]] += face_areas[f] / 3.0;

  const auto neighbors = VertexNeighbors(*mesh);
  Mesh with_normals = *mesh;
  ComputeVertexNormals(&with_normals);

  // Normals diffused at sigma / 2 steer the weights, as in trimesh2.
  std::vector<Eigen::Vector3d> normals =
      VertexFilter(*mesh, neighbors, areas, 0.5 * options.sigma).Apply(with_normals.normals, with_normals.normals);
  for (auto& n : normals) n.normalize();

  const VertexFilter filter(*mesh, neighbors, areas, options.sigma);
  std::vector<Eigen::Vector3d> displacement = filter.Apply(mesh->vertices, normals);
  for (int i = 0; i < nv; ++i) displacement[i] -= mesh->vertices[i];

  // trimesh2's "slightly better small-neighbourhood approximation": each face pulls its corners
  // toward the midpoints of the corner and the centroid.
  const double inv_sigma2 = 1.0 / (options.sigma * options.sigma);
  for (size_t f = 0; f < mesh->faces.size(); ++f) {
    const auto& face = mesh->faces[f];
    const Eigen::Vector3d centroid =
        (mesh->vertices[face[0]] + mesh->vertices[face[1]] + mesh->vertices[face[2]]) / 3.0;
    for (int k = 0; k < 3; ++k) {
      const int v = face[k];
      if (areas[v] <= 0) continue;
      const Eigen::Vector3d d = 0.5 * (centroid - mesh->vertices[v]);
      displacement[v] += (face_areas[f] / 3.0) / areas[v] * std::exp(-0.5 * inv_sigma2 * d.squaredNorm()) * d;
    }
  }

  if (options.second_laplacian) {
    const std::vector<Eigen::Vector3d> filtered = filter.Apply(displacement, normals);
    for (int i = 0; i < nv; ++i) mesh->vertices[i] += displacement[i] - filtered[i];
  } else {
    for (int i = 0; i < nv; ++i) mesh->vertices[i] += displacement[i];
  }
  if (had_normals) ComputeVertexNormals(mesh);
  GetLogger("core")->debug("smoothed {} vertices, sigma {:.4g}{}", nv, options.sigma,
                           options.second_laplacian ? " (second Laplacian)" : " (plain)");
  return Status::Ok();
}

}  // namespace m23
