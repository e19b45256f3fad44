// Cost functors of the geometry enhancement (reconstruct/enhancement.h). Internal: includes
// Ceres, so only enhancement.cc and the tests include it.
#pragma once

#include <ceres/ceres.h>

#include <Eigen/Core>
#include <utility>
#include <vector>

namespace m23::costs {

/// r = sqrt(weight) (x - x0) / scale: keeps a vertex near its input position.
struct PositionCost {
  PositionCost(const Eigen::Vector3d& x0, double weight, double scale) : x0_(x0), factor_(std::sqrt(weight) / scale) {}
  template <typename T>
  bool operator()(const T* x, T* residual) const {
    for (int k = 0; k < 3; ++k) residual[k] = T(factor_) * (x[k] - T(x0_[k]));
    return true;
  }
  static ceres::CostFunction* Create(const Eigen::Vector3d& x0, double weight, double scale) {
    return new ceres::AutoDiffCostFunction<PositionCost, 3, 3>(new PositionCost(x0, weight, scale));
  }

 private:
  Eigen::Vector3d x0_;
  double factor_;
};

/// r = sqrt(weight) (n(a, b, c) - target): the unit normal of triangle (a, b, c) matches a target.
struct FaceNormalCost {
  FaceNormalCost(const Eigen::Vector3d& target, double weight) : target_(target), factor_(std::sqrt(weight)) {}
  template <typename T>
  bool operator()(const T* a, const T* b, const T* c, T* residual) const {
    const T e1[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    const T e2[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    const T n[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
    const T length = ceres::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    if (!(length > T(0))) return false;  // degenerate: Ceres rejects the step
    for (int k = 0; k < 3; ++k) residual[k] = T(factor_) * (n[k] / length - T(target_[k]));
    return true;
  }
  static ceres::CostFunction* Create(const Eigen::Vector3d& target, double weight) {
    return new ceres::AutoDiffCostFunction<FaceNormalCost, 3, 3, 3, 3>(new FaceNormalCost(target, weight));
  }

 private:
  Eigen::Vector3d target_;
  double factor_;
};

/// r = sqrt(weight) (n_i(x) - target): the angle-weighted vertex normal of a vertex (the same
/// definition as ComputeVertexNormals, and so as the normals the maps interpolate) matches a
/// target. Parameter block 0 is the vertex, blocks 1.. its neighbours; each incident face is the
/// pair of blocks (b, c) that follow the vertex in the face's order.
struct VertexNormalCost {
  VertexNormalCost(const Eigen::Vector3d& target, double weight, std::vector<std::pair<int, int>> faces)
      : target_(target), factor_(std::sqrt(weight)), faces_(std::move(faces)) {}
  template <typename T>
  bool operator()(T const* const* x, T* residual) const {
    const T* a = x[0];
    T sum[3] = {T(0), T(0), T(0)};
    for (const auto& [bi, ci] : faces_) {
      const T* b = x[bi];
      const T* c = x[ci];
      const T e1[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
      const T e2[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
      const T n[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
      const T length = ceres::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
      if (!(length > T(0))) return false;  // degenerate: Ceres rejects the step
      const T angle = ceres::atan2(length, e1[0] * e2[0] + e1[1] * e2[1] + e1[2] * e2[2]);
      for (int k = 0; k < 3; ++k) sum[k] += angle * n[k] / length;
    }
    const T length = ceres::sqrt(sum[0] * sum[0] + sum[1] * sum[1] + sum[2] * sum[2]);
    if (!(length > T(0))) return false;
    for (int k = 0; k < 3; ++k) residual[k] = T(factor_) * (sum[k] / length - T(target_[k]));
    return true;
  }
  /// `faces`: per incident face, the parameter-block indices (1..blocks-1) of its other corners.
  static ceres::CostFunction* Create(const Eigen::Vector3d& target, double weight,
                                     std::vector<std::pair<int, int>> faces, int blocks) {
    auto* cost = new ceres::DynamicAutoDiffCostFunction<VertexNormalCost, 8>(
        new VertexNormalCost(target, weight, std::move(faces)));
    for (int k = 0; k < blocks; ++k) cost->AddParameterBlock(3);
    cost->SetNumResiduals(3);
    return cost;
  }

 private:
  Eigen::Vector3d target_;
  double factor_;
  std::vector<std::pair<int, int>> faces_;
};

/// A vertex's one-ring as VertexNormalCost takes it: `vertices[0]` the vertex, then its
/// neighbours; `faces` per incident face the indices into `vertices` of its other two corners.
struct VertexFan {
  std::vector<int> vertices;
  std::vector<std::pair<int, int>> faces;
};

/// The fan of `vertex` from its incident faces, each given as the (b, c) mesh indices that follow
/// it in the face's order.
inline VertexFan MakeVertexFan(int vertex, const std::vector<std::pair<int, int>>& incident) {
  VertexFan fan{{vertex}, {}};
  auto index_of = [&fan](int v) {
    for (size_t k = 0; k < fan.vertices.size(); ++k)
      if (fan.vertices[k] == v) return static_cast<int>(k);
    fan.vertices.push_back(v);
    return static_cast<int>(fan.vertices.size()) - 1;
  };
  for (const auto& [b, c] : incident) {
    const int bi = index_of(b);
    fan.faces.emplace_back(bi, index_of(c));
  }
  return fan;
}

/// r = sqrt(weight) (N . (b - a)) / scale: an edge orthogonal to the normal N at its ends.
struct EdgeOrthogonalityCost {
  EdgeOrthogonalityCost(const Eigen::Vector3d& normal, double weight, double scale)
      : normal_(normal), factor_(std::sqrt(weight) / scale) {}
  template <typename T>
  bool operator()(const T* a, const T* b, T* residual) const {
    residual[0] =
        T(factor_) * (T(normal_[0]) * (b[0] - a[0]) + T(normal_[1]) * (b[1] - a[1]) + T(normal_[2]) * (b[2] - a[2]));
    return true;
  }
  static ceres::CostFunction* Create(const Eigen::Vector3d& normal, double weight, double scale) {
    return new ceres::AutoDiffCostFunction<EdgeOrthogonalityCost, 1, 3, 3>(
        new EdgeOrthogonalityCost(normal, weight, scale));
  }

 private:
  Eigen::Vector3d normal_;
  double factor_;
};

}  // namespace m23::costs
