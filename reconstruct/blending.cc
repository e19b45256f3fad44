#include "reconstruct/blending.h"

#include <Eigen/CholmodSupport>
#include <Eigen/SparseCore>
#include <chrono>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "core/logging.h"

namespace m23 {

Status BlendingOptions::Check() const {
  if (!(edge_weight >= 0)) return InvalidInput("edge_weight: must be >= 0");
  if (!(unseen_weight > 0)) return InvalidInput("unseen_weight: must be > 0");
  if (!(regularization > 0)) return InvalidInput("regularization: must be > 0");
  if (!(visibility_tolerance > 0)) return InvalidInput("visibility_tolerance: must be > 0 edge lengths");
  if (!(border_px >= 0)) return InvalidInput("border_px: must be >= 0 pixels");
  if (!(min_cosine >= 0 && min_cosine < 1)) return InvalidInput("min_cosine: must be in [0, 1)");
  return Status::Ok();
}

Json BlendResult::ToJson() const {
  return {{"vertices", normals.size()}, {"seen_vertices", seen_vertices}, {"seconds", seconds}};
}

StatusOr<std::vector<std::vector<VertexSample>>> MapNormalsToVertices(const RayCaster& caster,
                                                                      const std::vector<AlignedView>& views,
                                                                      const BlendingOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
  const Mesh& mesh = caster.mesh();
  const double tolerance = options.visibility_tolerance * MeanEdgeLength(mesh);
  std::vector<std::vector<VertexSample>> samples(mesh.vertices.size());
  for (size_t v = 0; v < views.size(); ++v) {
    const AlignedView& view = views[v];
    if (view.map.normals.cols != view.intrinsics.width || view.map.normals.rows != view.intrinsics.height) {
      return InvalidInput("view " + std::to_string(v) + ": normal map and camera sizes differ");
    }
    if (!view.confidence.empty() && view.confidence.size() != view.map.normals.size()) {
      return InvalidInput("view " + std::to_string(v) + ": confidence and normal map sizes differ");
    }
    const RenderedView render = caster.Render(view.intrinsics, view.cam_from_world);
    cv::Mat border;
    cv::distanceTransform(view.map.mask, border, cv::DIST_L2, 3);
    const Eigen::Matrix3d rotation = view.cam_from_world.RotationMatrix();
    std::vector<Eigen::Vector3d> in_cam(mesh.vertices.size());
    for (size_t i = 0; i < mesh.vertices.size(); ++i) in_cam[i] = view.cam_from_world * mesh.vertices[i];
    const std::vector<Eigen::Vector2d> pixels = view.intrinsics.ProjectMany(in_cam);
    for (size_t i = 0; i < mesh.vertices.size(); ++i) {
      const Eigen::Vector3d& x = in_cam[i];
      if (x.z() <= 0) continue;
      const int px = static_cast<int>(std::lround(pixels[i].x())), py = static_cast<int>(std::lround(pixels[i].y()));
      if (px < 0 || py < 0 || px >= view.intrinsics.width || py >= view.intrinsics.height) continue;
      const float depth = render.depth.at<float>(py, px);
      if (!(std::abs(depth - x.z()) < tolerance)) continue;  // NaN (no hit) fails too
      if (!view.map.mask.at<uint8_t>(py, px)) continue;
      const double cosine = -x.normalized().dot(rotation * mesh.normals[i]);
      if (cosine < options.min_cosine) continue;
      // Bilinear sample over the valid neighbours.
      const double fx = std::clamp(pixels[i].x(), 0.0, view.intrinsics.width - 1.0);
      const double fy = std::clamp(pixels[i].y(), 0.0, view.intrinsics.height - 1.0);
      const int x0 = static_cast<int>(std::floor(fx)), y0 = static_cast<int>(std::floor(fy));
      Eigen::Vector3d n = Eigen::Vector3d::Zero();
      for (int dy = 0; dy < 2; ++dy) {
        for (int dx = 0; dx < 2; ++dx) {
          const int sx = std::min(x0 + dx, view.intrinsics.width - 1),
                    sy = std::min(y0 + dy, view.intrinsics.height - 1);
          if (!view.map.mask.at<uint8_t>(sy, sx)) continue;
          const double w = (dx ? fx - x0 : 1 - (fx - x0)) * (dy ? fy - y0 : 1 - (fy - y0));
          const cv::Vec3f m = view.map.normals.at<cv::Vec3f>(sy, sx);
          n += w * Eigen::Vector3d(m[0], m[1], m[2]);
        }
      }
      if (n.norm() < 1e-9) continue;
      double weight = cosine;
      if (options.border_px > 0) weight *= std::min(1.0, border.at<float>(py, px) / options.border_px);
      if (!view.confidence.empty()) weight *= std::clamp<double>(view.confidence.at<float>(py, px), 0.0, 1.0);
      if (weight <= 0) continue;
      samples[i].push_back({static_cast<int>(v), rotation.transpose() * n.normalized(), weight});
    }
  }
  return samples;
}

StatusOr<BlendResult> BlendNormals(const RayCaster& caster, const std::vector<AlignedView>& views,
                                   const BlendingOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  M23_ASSIGN_OR_RETURN(const auto samples, MapNormalsToVertices(caster, views, options));
  const Mesh& mesh = caster.mesh();
  const int n = static_cast<int>(mesh.vertices.size());
  std::vector<Eigen::Triplet<double>> triplets;
  Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(n, 3);
  BlendResult result;
  result.views_per_vertex.assign(n, 0);
  for (int i = 0; i < n; ++i) {
    double w_total = options.regularization;
    Eigen::Vector3d b = options.regularization * mesh.normals[i];
    for (const VertexSample& s : samples[i]) {
      w_total += s.weight;
      b += s.weight * s.normal;
    }
    if (samples[i].empty()) {
      w_total += options.unseen_weight;
      b += options.unseen_weight * mesh.normals[i];
    } else {
      ++result.seen_vertices;
    }
    result.views_per_vertex[i] = static_cast<int>(samples[i].size());
    triplets.emplace_back(i, i, w_total);
    rhs.row(i) += b.transpose();
  }
  // Edge terms: per view that sees both ends, its own difference; the mesh's where none does.
  for (const auto& [i, j] : UniqueEdges(mesh)) {
    double w_sum = 0;
    Eigen::Vector3d g = Eigen::Vector3d::Zero();
    for (const VertexSample& a : samples[i]) {
      for (const VertexSample& b : samples[j]) {
        if (a.view != b.view) continue;
        const double w = options.edge_weight * std::min(a.weight, b.weight);
        w_sum += w;
        g += w * (a.normal - b.normal);
      }
    }
    if (w_sum == 0) {
      w_sum = options.unseen_weight;
      g = options.unseen_weight * (mesh.normals[i] - mesh.normals[j]);
    }
    triplets.emplace_back(i, i, w_sum);
    triplets.emplace_back(j, j, w_sum);
    triplets.emplace_back(i, j, -w_sum);
    triplets.emplace_back(j, i, -w_sum);
    rhs.row(i) += g.transpose();
    rhs.row(j) -= g.transpose();
  }
  Eigen::SparseMatrix<double> a(n, n);
  a.setFromTriplets(triplets.begin(), triplets.end());
  Eigen::CholmodSupernodalLLT<Eigen::SparseMatrix<double>> solver;
  solver.compute(a);
  if (solver.info() != Eigen::Success) return Failed("blending: the sparse Cholesky factorisation failed");
  const Eigen::MatrixXd x = solver.solve(rhs);
  if (solver.info() != Eigen::Success) return Failed("blending: the sparse solve failed");
  result.normals.resize(n);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d v = x.row(i).transpose();
    result.normals[i] = v.norm() > 1e-12 ? Eigen::Vector3d(v.normalized()) : mesh.normals[i];
  }
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  GetLogger("reconstruct")
      ->info("blend: {} of {} vertices seen by {} views, {:.2f} s", result.seen_vertices, n, views.size(),
             result.seconds);
  return result;
}

}  // namespace m23
