#include "reconstruct/baselines/nehab.h"

#include <Eigen/CholmodSupport>
#include <Eigen/Geometry>
#include <Eigen/SparseCore>
#include <chrono>
#include <cmath>

#include "core/logging.h"

namespace m23 {

Status NehabOptions::Check() const {
  if (!(lambda > 0 && lambda < 1)) return InvalidInput("lambda: must be in (0, 1)");
  if (weighting != "unsquared" && weighting != "squared") {
    return InvalidInput("weighting: must be unsquared or squared, got '" + weighting + "'");
  }
  if (iterations < 1) return InvalidInput("iterations: must be at least 1");
  if (!(correction_sigma_edges >= 0)) return InvalidInput("correction_sigma_edges: must be >= 0");
  if (anchor != "input" && anchor != "original") {
    return InvalidInput("anchor: must be input or original, got '" + anchor + "'");
  }
  return Status::Ok();
}

Json NehabResult::ToJson() const {
  return {{"iterations", iterations}, {"rms_step", rms_step}, {"seconds", seconds}};
}

std::vector<Eigen::Vector3d> DiffuseVertexField(const std::vector<std::vector<int>>& neighbors,
                                                std::vector<Eigen::Vector3d> field, int steps) {
  std::vector<Eigen::Vector3d> next(field.size());
  for (int s = 0; s < steps; ++s) {
    for (size_t i = 0; i < field.size(); ++i) {
      Eigen::Vector3d sum = field[i];
      for (int j : neighbors[i]) sum += field[j];
      next[i] = sum / static_cast<double>(1 + neighbors[i].size());
    }
    field.swap(next);
  }
  return field;
}

int DiffusionStepsForSigma(double sigma_edges) {
  return static_cast<int>(std::lround(sigma_edges * sigma_edges / 0.43));
}

namespace {

// Nehab et al.'s normal correction: rotate each measured normal by the rotation that takes its
// low-passed version onto the low-passed normal of the positions.
std::vector<Eigen::Vector3d> CorrectNormals(const Mesh& mesh, const std::vector<std::vector<int>>& neighbors,
                                            const std::vector<Eigen::Vector3d>& targets, int steps) {
  if (steps == 0) return targets;
  const std::vector<Eigen::Vector3d> low_targets = DiffuseVertexField(neighbors, targets, steps);
  const std::vector<Eigen::Vector3d> low_mesh = DiffuseVertexField(neighbors, mesh.normals, steps);
  std::vector<Eigen::Vector3d> out(targets.size());
  for (size_t i = 0; i < targets.size(); ++i) {
    if (low_targets[i].norm() < 1e-9 || low_mesh[i].norm() < 1e-9) {
      out[i] = targets[i];
      continue;
    }
    const Eigen::Quaterniond q = Eigen::Quaterniond::FromTwoVectors(low_targets[i], low_mesh[i]);
    out[i] = (q * targets[i]).normalized();
  }
  return out;
}

}  // namespace

StatusOr<NehabResult> IteratedNehab(const Mesh& input, const std::vector<Eigen::Vector3d>& targets,
                                    const std::vector<double>& confidence, const NehabOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
  M23_RETURN_IF_ERROR(ValidateMesh(input, "nehab"));
  const size_t nv = input.vertices.size();
  if (targets.size() != nv) {
    return InvalidInput("nehab: " + std::to_string(targets.size()) + " target normals for " + std::to_string(nv) +
                        " vertices");
  }
  if (!confidence.empty() && confidence.size() != nv) {
    return InvalidInput("nehab: " + std::to_string(confidence.size()) + " confidences for " + std::to_string(nv) +
                        " vertices");
  }
  for (double c : confidence) {
    if (!(c > 0 && c < 1)) return InvalidInput("nehab: position confidences must be in (0, 1)");
  }
  const auto start = std::chrono::steady_clock::now();
  const auto neighbors = VertexNeighbors(input);
  const auto vertex_faces = VertexFaces(input);
  const int steps = DiffusionStepsForSigma(options.correction_sigma_edges);
  const bool squared = options.weighting == "squared";
  const double lambda_p = squared ? std::sqrt(options.lambda) : options.lambda;
  const double lambda_n = squared ? std::sqrt(1 - options.lambda) : 1 - options.lambda;

  NehabResult result;
  result.mesh = input;
  Mesh& mesh = result.mesh;
  if (!mesh.has_normals()) ComputeVertexNormals(&mesh);
  const std::vector<Eigen::Vector3d> original = input.vertices;
  Eigen::CholmodSupernodalLLT<Eigen::SparseMatrix<double>> solver;
  bool analysed = false;
  for (int it = 0; it < options.iterations; ++it) {
    ComputeVertexNormals(&mesh);
    const std::vector<Eigen::Vector3d> n = CorrectNormals(mesh, neighbors, targets, steps);
    const std::vector<Eigen::Vector3d>& anchor = options.anchor == "input" ? mesh.vertices : original;
    const std::vector<Eigen::Vector3d>& p = mesh.vertices;
    // Rows of A t = b, accumulated directly into the normal equations A^T A t = A^T b.
    std::vector<Eigen::Triplet<double>> triplets;
    triplets.reserve(nv + 9 * input.faces.size() * 4);
    Eigen::VectorXd rhs = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(nv));
    for (size_t i = 0; i < nv; ++i) {
      const double c = confidence.empty() ? 0.5 : confidence[i];
      // Position row: w_p (t_i + (p_i - a_i) . n_i) = 0.
      const double wp = lambda_p * c;
      const double bp = -wp * (p[i] - anchor[i]).dot(n[i]);
      triplets.emplace_back(i, i, wp * wp);
      rhs[static_cast<Eigen::Index>(i)] += wp * bp;
      // Normal rows: w_n n_i . (x_k - x_j) = 0 for the edge (j, k) opposite i in each face.
      if (vertex_faces[i].empty()) continue;
      const double wn = lambda_n * (1 - c) / std::sqrt(static_cast<double>(vertex_faces[i].size()));
      for (int f : vertex_faces[i]) {
        const auto& face = input.faces[f];
        int corner = 0;
        while (face[corner] != static_cast<int>(i)) ++corner;
        const int j = face[(corner + 1) % 3], k = face[(corner + 2) % 3];
        const double cj = -wn * n[i].dot(n[j]), ck = wn * n[i].dot(n[k]);
        const double b = -wn * n[i].dot(p[k] - p[j]);
        triplets.emplace_back(j, j, cj * cj);
        triplets.emplace_back(k, k, ck * ck);
        triplets.emplace_back(j, k, cj * ck);
        triplets.emplace_back(k, j, cj * ck);
        rhs[j] += cj * b;
        rhs[k] += ck * b;
      }
    }
    Eigen::SparseMatrix<double> a(static_cast<Eigen::Index>(nv), static_cast<Eigen::Index>(nv));
    a.setFromTriplets(triplets.begin(), triplets.end());
    if (!analysed) {
      solver.analyzePattern(a);
      analysed = true;
    }
    solver.factorize(a);
    if (solver.info() != Eigen::Success) return Failed("nehab: the sparse Cholesky factorisation failed");
    const Eigen::VectorXd t = solver.solve(rhs);
    if (solver.info() != Eigen::Success) return Failed("nehab: the sparse solve failed");
    for (size_t i = 0; i < nv; ++i) mesh.vertices[i] += t[static_cast<Eigen::Index>(i)] * n[i];
    const double rms = std::sqrt(t.squaredNorm() / static_cast<double>(nv));
    result.rms_step.push_back(rms);
    GetLogger("reconstruct")->debug("nehab: iteration {}: rms step {:.3g}", it + 1, rms);
    ++result.iterations;
  }
  ComputeVertexNormals(&mesh);
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  GetLogger("reconstruct")->info("nehab: {} iterations, {:.2f} s", result.iterations, result.seconds);
  return result;
}

}  // namespace m23
