#include "reconstruct/enhancement.h"

#include <Eigen/CholmodSupport>
#include <Eigen/SparseCore>
#include <chrono>
#include <cmath>
#include <thread>

#include "core/logging.h"
#include "reconstruct/internal/enhancement_costs.h"

namespace m23 {

Status EnhancementOptions::Check() const {
  M23_RETURN_IF_ERROR(CheckOptionFields(*this));
  if (position_weight > position_weight_start) {
    return InvalidInput("position_weight: must be at most position_weight_start");
  }
  return Status::Ok();
}

double EnhancementOptions::PositionWeightAt(int step) const {
  return std::max(position_weight, position_weight_start * std::pow(0.5, step));
}

Json EnhancementStep::ToJson() const {
  return {{"position_weight", position_weight},
          {"initial_cost", initial_cost},
          {"final_cost", final_cost},
          {"seconds", seconds},
          {"usable", usable}};
}

Json EnhancementResult::ToJson() const {
  Json steps_json = Json::array();
  for (const EnhancementStep& s : steps) steps_json.push_back(s.ToJson());
  return {{"steps", steps_json},
          {"final_cost", steps.empty() ? 0.0 : steps.back().final_cost},
          {"seconds", seconds},
          {"usable", usable}};
}

// ---- the low-band projection ------------------------------------------------------------------

struct DisplacementHighPass::Impl {
  bool active = false;
  size_t vertices = 0;
  Eigen::CholmodSupernodalLLT<Eigen::SparseMatrix<double>> solver;
};

DisplacementHighPass::DisplacementHighPass() : impl_(std::make_unique<Impl>()) {}
DisplacementHighPass::DisplacementHighPass(DisplacementHighPass&&) noexcept = default;
DisplacementHighPass& DisplacementHighPass::operator=(DisplacementHighPass&&) noexcept = default;
DisplacementHighPass::~DisplacementHighPass() = default;

StatusOr<DisplacementHighPass> DisplacementHighPass::Create(const Mesh& mesh, double wavelength_frac) {
  DisplacementHighPass filter;
  filter.impl_->vertices = mesh.vertices.size();
  if (!(wavelength_frac > 0)) return filter;
  const double edge = MeanEdgeLength(mesh);
  if (!(edge > 0)) return InvalidInput("enhancement: the mesh has no edge length");
  const double wavelength_edges = wavelength_frac * 2 * BoundingSphere(mesh.vertices).radius / edge;
  // On a regular triangulation of spacing h the umbrella operator is about -1.5 h^2 times the
  // Laplacian, so a wave of wavelength lambda (in edges) has eigenvalue 1.5 (2 pi / lambda)^2:
  // (I + t L)^-1 halves it where t = lambda^2 / (1.5 (2 pi)^2).
  const double t = wavelength_edges * wavelength_edges / (1.5 * 4 * M_PI * M_PI);
  const auto neighbors = VertexNeighbors(mesh);
  std::vector<Eigen::Triplet<double>> triplets;
  for (size_t i = 0; i < neighbors.size(); ++i) {
    const int row = static_cast<int>(i);
    triplets.emplace_back(row, row, 1 + t * static_cast<double>(neighbors[i].size()));
    for (int j : neighbors[i]) triplets.emplace_back(row, j, -t);
  }
  const auto n = static_cast<Eigen::Index>(mesh.vertices.size());
  Eigen::SparseMatrix<double> a(n, n);
  a.setFromTriplets(triplets.begin(), triplets.end());
  filter.impl_->solver.compute(a);
  if (filter.impl_->solver.info() != Eigen::Success) {
    return Failed("enhancement: the factorisation of the low-band filter failed");
  }
  filter.impl_->active = true;
  return filter;
}

Status DisplacementHighPass::Apply(const std::vector<Eigen::Vector3d>& anchor,
                                   std::vector<Eigen::Vector3d>* vertices) const {
  if (!impl_->active) return Status::Ok();
  const size_t n = impl_->vertices;
  if (anchor.size() != n || vertices->size() != n) {
    return InvalidInput("enhancement: the low-band filter was made for " + std::to_string(n) + " vertices");
  }
  Eigen::MatrixXd d(static_cast<Eigen::Index>(n), 3);
  for (size_t i = 0; i < n; ++i) d.row(static_cast<Eigen::Index>(i)) = ((*vertices)[i] - anchor[i]).transpose();
  const Eigen::MatrixXd low = impl_->solver.solve(d);
  if (impl_->solver.info() != Eigen::Success) return Failed("enhancement: the low-band solve failed");
  for (size_t i = 0; i < n; ++i) (*vertices)[i] -= low.row(static_cast<Eigen::Index>(i)).transpose();
  return Status::Ok();
}

// ---- one step ---------------------------------------------------------------------------------

StatusOr<EnhancementStep> EnhanceStep(const Mesh& current, const std::vector<Eigen::Vector3d>& anchor,
                                      const FaceTargets& targets, double position_weight,
                                      const EnhancementOptions& options, const DisplacementHighPass* high_pass,
                                      Mesh* out) {
  M23_RETURN_IF_ERROR(options.Check());
  M23_RETURN_IF_ERROR(ValidateMesh(current, "enhancement"));
  const size_t nv = current.vertices.size(), nf = current.faces.size();
  if (anchor.size() != nv) {
    return InvalidInput("enhancement: " + std::to_string(anchor.size()) + " anchor positions for " +
                        std::to_string(nv) + " vertices");
  }
  if (targets.normals.size() != nf) {
    return InvalidInput("enhancement: " + std::to_string(targets.normals.size()) + " target normals for " +
                        std::to_string(nf) + " faces");
  }
  if (!targets.weights.empty() && targets.weights.size() != nf) {
    return InvalidInput("enhancement: " + std::to_string(targets.weights.size()) + " target weights for " +
                        std::to_string(nf) + " faces");
  }
  for (size_t f = 0; f < nf; ++f) {
    if (!targets.normals[f].allFinite() || std::abs(targets.normals[f].norm() - 1) > 1e-3) {
      return InvalidInput("enhancement: the target normal of face " + std::to_string(f) + " is not a unit vector");
    }
    if (!targets.weights.empty() && !(targets.weights[f] >= 0 && std::isfinite(targets.weights[f]))) {
      return InvalidInput("enhancement: the target weight of face " + std::to_string(f) + " is not >= 0");
    }
  }
  if (!(position_weight > 0) || !std::isfinite(position_weight)) {
    return InvalidInput("enhancement: the position weight must be > 0");
  }
  const auto start = std::chrono::steady_clock::now();
  Mesh mesh = current;
  if (!mesh.has_normals()) ComputeVertexNormals(&mesh);
  const double scale = MeanEdgeLength(mesh);
  const std::vector<double> face_areas = FaceAreas(mesh);
  double mean_face_area = 0;
  for (double a : face_areas) mean_face_area += a;
  mean_face_area /= static_cast<double>(nf);
  if (!(scale > 0) || !(mean_face_area > 0)) return InvalidInput("enhancement: the mesh has no area");
  std::vector<double> vertex_areas(nv, 0.0);
  for (size_t f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k) vertex_areas[mesh.faces[f][k]] += face_areas[f] / 3;

  std::vector<double> x(3 * nv);
  for (size_t i = 0; i < nv; ++i)
    for (int k = 0; k < 3; ++k) x[3 * i + k] = mesh.vertices[i][k];

  ceres::Problem problem;
  for (size_t f = 0; f < nf; ++f) {
    const double w = (targets.weights.empty() ? 1.0 : targets.weights[f]) * face_areas[f] / mean_face_area;
    if (!(w > 0)) continue;
    const auto& face = mesh.faces[f];
    problem.AddResidualBlock(costs::FaceEdgesCost::Create(targets.normals[f], w, scale), nullptr, &x[3 * face[0]],
                             &x[3 * face[1]], &x[3 * face[2]]);
  }
  for (size_t i = 0; i < nv; ++i) {
    if (!(vertex_areas[i] > 0)) continue;
    const double a = 2 * vertex_areas[i] / mean_face_area;
    problem.AddResidualBlock(costs::AnchorCost::Create(anchor[i], mesh.vertices[i], mesh.normals[i],
                                                       position_weight * a, options.tangential_weight * a, scale),
                             nullptr, &x[3 * i]);
    if (options.motion == "normal") problem.SetManifold(&x[3 * i], new costs::LineManifold(mesh.normals[i]));
  }

  ceres::Solver::Options solver;
  if (options.linear_solver == "cholesky") {
    solver.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
    solver.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
  } else {
    solver.linear_solver_type = ceres::CGNR;
    solver.preconditioner_type = ceres::JACOBI;
    solver.eta = 1e-4;
    solver.max_linear_solver_iterations = 5000;
  }
  // The problem is linear: with a negligible damping the first step is the exact solution (a
  // second one, only confirming it, would cost another factorisation).
  solver.initial_trust_region_radius = 1e10;
  solver.max_num_iterations = 1;
  solver.num_threads = options.threads > 0 ? options.threads : static_cast<int>(std::thread::hardware_concurrency());
  solver.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(solver, &problem, &summary);

  EnhancementStep step;
  step.position_weight = position_weight;
  step.initial_cost = summary.initial_cost;
  step.final_cost = summary.final_cost;
  step.usable = summary.IsSolutionUsable() && summary.final_cost <= summary.initial_cost;
  if (!step.usable) return Failed("enhancement: the solve failed: " + summary.BriefReport());
  for (size_t i = 0; i < nv; ++i) mesh.vertices[i] = {x[3 * i], x[3 * i + 1], x[3 * i + 2]};
  if (high_pass) M23_RETURN_IF_ERROR(high_pass->Apply(anchor, &mesh.vertices));
  mesh.normals.clear();
  mesh.face_normals.clear();
  ComputeVertexNormals(&mesh);
  *out = std::move(mesh);
  step.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  GetLogger("reconstruct")
      ->debug("enhance step: position weight {:.3g}, cost {:.4g} -> {:.4g}, {:.1f} s", position_weight,
              step.initial_cost, step.final_cost, step.seconds);
  return step;
}

StatusOr<EnhancementResult> EnhanceGeometry(const Mesh& input, const FaceTargets& targets,
                                            const EnhancementOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
  M23_RETURN_IF_ERROR(ValidateMesh(input, "enhancement"));
  const auto start = std::chrono::steady_clock::now();
  M23_ASSIGN_OR_RETURN(const DisplacementHighPass high_pass,
                       DisplacementHighPass::Create(input, options.anchor_wavelength_frac));
  EnhancementResult result;
  result.mesh = input;
  result.mesh.face_normals.clear();
  if (!result.mesh.has_normals()) ComputeVertexNormals(&result.mesh);
  for (int k = 0; k < options.iterations; ++k) {
    Mesh next;
    M23_ASSIGN_OR_RETURN(EnhancementStep step, EnhanceStep(result.mesh, input.vertices, targets,
                                                           options.PositionWeightAt(k), options, &high_pass, &next));
    result.mesh = std::move(next);
    result.steps.push_back(step);
  }
  result.usable = true;
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  result.report =
      "steps " + std::to_string(result.steps.size()) + ", final cost " + std::to_string(result.steps.back().final_cost);
  GetLogger("reconstruct")->info("enhance: {} steps, {:.1f} s", result.steps.size(), result.seconds);
  return result;
}

FaceTargets FaceTargetsFromVertexNormals(const Mesh& mesh, const std::vector<Eigen::Vector3d>& vertex_normals) {
  FaceTargets targets;
  targets.normals.reserve(mesh.faces.size());
  targets.weights.assign(mesh.faces.size(), 1.0);
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    const auto& face = mesh.faces[f];
    const Eigen::Vector3d sum = vertex_normals[face[0]] + vertex_normals[face[1]] + vertex_normals[face[2]];
    if (sum.norm() > 1e-12) {
      targets.normals.push_back(sum.normalized());
    } else {
      targets.normals.push_back(Eigen::Vector3d::UnitZ());  // no direction: the face gets no weight
      targets.weights[f] = 0;
    }
  }
  return targets;
}

}  // namespace m23
