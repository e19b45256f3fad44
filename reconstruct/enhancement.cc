#include "reconstruct/enhancement.h"

#include <chrono>
#include <thread>

#include "core/logging.h"
#include "reconstruct/enhancement_costs.h"

namespace m23 {

Status EnhancementOptions::Check() const {
  if (!(position_weight > 0)) return InvalidInput("position_weight: must be > 0");
  if (!(normal_weight > 0)) return InvalidInput("normal_weight: must be > 0");
  if (normal_term != "face" && normal_term != "edge") {
    return InvalidInput("normal_term: must be face or edge, got '" + normal_term + "'");
  }
  if (!(vertex_weight >= 0)) return InvalidInput("vertex_weight: must be >= 0");
  if (linear_solver != "cgnr" && linear_solver != "cholesky") {
    return InvalidInput("linear_solver: must be cgnr or cholesky, got '" + linear_solver + "'");
  }
  if (max_iterations < 1) return InvalidInput("max_iterations: must be at least 1");
  if (threads < 0) return InvalidInput("threads: must be >= 0 (0: all cores)");
  return Status::Ok();
}

Json EnhancementResult::ToJson() const {
  return {{"initial_cost", initial_cost},
          {"final_cost", final_cost},
          {"iterations", iterations},
          {"seconds", seconds},
          {"usable", usable}};
}

namespace {

// One VertexNormalCost per vertex over its one-ring, weighted by the vertex's area.
void AddVertexNormalCosts(const Mesh& mesh, const std::vector<Eigen::Vector3d>& targets,
                          const std::vector<double>& vertex_areas, double mean_face_area, double weight,
                          std::vector<double>& x, ceres::Problem* problem) {
  std::vector<std::vector<std::pair<int, int>>> incident(mesh.vertices.size());  // (b, c) vertex ids
  for (const auto& face : mesh.faces)
    for (int k = 0; k < 3; ++k) incident[face[k]].emplace_back(face[(k + 1) % 3], face[(k + 2) % 3]);
  for (size_t i = 0; i < mesh.vertices.size(); ++i) {
    if (incident[i].empty() || vertex_areas[i] <= 0) continue;
    costs::VertexFan fan = costs::MakeVertexFan(static_cast<int>(i), incident[i]);
    std::vector<double*> parameters;
    for (int v : fan.vertices) parameters.push_back(&x[3 * static_cast<size_t>(v)]);
    const int blocks = static_cast<int>(fan.vertices.size());
    problem->AddResidualBlock(costs::VertexNormalCost::Create(targets[i], weight * vertex_areas[i] / mean_face_area,
                                                              std::move(fan.faces), blocks),
                              nullptr, parameters);
  }
}

}  // namespace

StatusOr<EnhancementResult> EnhanceGeometry(const Mesh& input, const std::vector<Eigen::Vector3d>& targets,
                                            const EnhancementOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
  M23_RETURN_IF_ERROR(ValidateMesh(input, "enhancement"));
  if (targets.size() != input.vertices.size()) {
    return InvalidInput("enhancement: " + std::to_string(targets.size()) + " target normals for " +
                        std::to_string(input.vertices.size()) + " vertices");
  }
  const auto start = std::chrono::steady_clock::now();
  const int nv = static_cast<int>(input.vertices.size());
  const double scale = MeanEdgeLength(input);
  const std::vector<double> face_areas = FaceAreas(input);
  double mean_face_area = 0;
  for (double a : face_areas) mean_face_area += a;
  mean_face_area /= static_cast<double>(face_areas.size());
  std::vector<double> vertex_areas(nv, 0.0);
  for (size_t f = 0; f < input.faces.size(); ++f)
    for (int k = 0; k < 3; ++k) vertex_areas[input.faces[f][k]] += face_areas[f] / 3;

  EnhancementResult result;
  result.mesh = input;
  std::vector<double> x(3 * static_cast<size_t>(nv));
  for (int i = 0; i < nv; ++i)
    for (int k = 0; k < 3; ++k) x[3 * i + k] = input.vertices[i][k];

  ceres::Problem problem;
  for (int i = 0; i < nv; ++i) {
    problem.AddResidualBlock(
        costs::PositionCost::Create(input.vertices[i], options.position_weight * vertex_areas[i] / mean_face_area * 2,
                                    scale),
        nullptr, &x[3 * i]);
  }
  if (options.vertex_weight > 0)
    AddVertexNormalCosts(input, targets, vertex_areas, mean_face_area, options.vertex_weight, x, &problem);
  for (size_t f = 0; f < input.faces.size(); ++f) {
    const auto& face = input.faces[f];
    if (face_areas[f] <= 0) continue;
    const double w = options.normal_weight * face_areas[f] / mean_face_area;
    if (options.normal_term == "face") {
      const Eigen::Vector3d target = (targets[face[0]] + targets[face[1]] + targets[face[2]]).normalized();
      problem.AddResidualBlock(costs::FaceNormalCost::Create(target, w), nullptr, &x[3 * face[0]], &x[3 * face[1]],
                               &x[3 * face[2]]);
    } else {
      for (int k = 0; k < 3; ++k) {
        const int a = face[k], b = face[(k + 1) % 3];
        const Eigen::Vector3d n = (targets[a] + targets[b]).normalized();
        problem.AddResidualBlock(costs::EdgeOrthogonalityCost::Create(n, w, scale), nullptr, &x[3 * a], &x[3 * b]);
      }
    }
  }
  ceres::Solver::Options solver;
  if (options.linear_solver == "cholesky") {
    solver.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
    solver.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
  } else {
    // Steps by Jacobi-preconditioned conjugate gradients, without the factorisation's fill-in
    // (the vertex term couples each vertex's two-ring). Solved to a relative residual of 1e-3
    // (Ceres's default 0.1 leaves the armadillo 0.8 degree short of the factorisation's minimum;
    // at 1e-3 it is within 0.05 degree, in half the time for the face term and a sixth with
    // the vertex term).
    solver.linear_solver_type = ceres::CGNR;
    solver.preconditioner_type = ceres::JACOBI;
    solver.eta = 1e-3;
    solver.max_linear_solver_iterations = 2000;
  }
  solver.max_num_iterations = options.max_iterations;
  solver.num_threads = options.threads > 0 ? options.threads : static_cast<int>(std::thread::hardware_concurrency());
  solver.minimizer_progress_to_stdout = false;
  solver.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(solver, &problem, &summary);

  for (int i = 0; i < nv; ++i) result.mesh.vertices[i] = {x[3 * i], x[3 * i + 1], x[3 * i + 2]};
  result.mesh.normals.clear();
  ComputeVertexNormals(&result.mesh);
  result.initial_cost = summary.initial_cost;
  result.final_cost = summary.final_cost;
  result.iterations = static_cast<int>(summary.iterations.size());
  result.report = summary.BriefReport();
  result.usable = summary.IsSolutionUsable() && summary.final_cost <= summary.initial_cost;
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  auto log = GetLogger("reconstruct");
  log->info("enhance: {} ({:.1f} s)", result.report, result.seconds);
  log->debug("enhance: {}", summary.FullReport());
  return result;
}

}  // namespace m23
