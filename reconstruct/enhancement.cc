#include "reconstruct/enhancement.h"

#include <Eigen/SparseCore>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <future>
#include <opencv2/core/utility.hpp>
#include <thread>
#include <utility>

#include "core/logging.h"
#include "reconstruct/internal/enhancement_costs.h"
#include "reconstruct/sparse_cholesky.h"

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

// ---- the vertex graph's lower triangle ----------------------------------------------------------

namespace {

// The lower triangle of a symmetric matrix with d unknowns per vertex that couples the vertices
// of each edge, in compressed columns with zero values. Column d j + c holds, in order, the rows
// d j + c .. d j + d - 1 of vertex j's own block, then the d rows of each neighbour i > j
// (UniqueEdges' order). `edge_start[j]`.. are vertex j's edges (j, i > j) in `edge_to`.
struct VertexGraphPattern {
  std::vector<int> edge_start, edge_to;
  size_t repeated = 0;  // edges (a, a) of faces that repeat a vertex, left out of edge_to
  Eigen::SparseMatrix<double> matrix;
};

VertexGraphPattern BuildVertexGraphPattern(const Mesh& mesh, int d) {
  const size_t vertices = mesh.vertices.size();
  VertexGraphPattern out;
  std::vector<std::pair<int, int>> edges = UniqueEdges(mesh);
  // A face that repeats a vertex gives an edge (a, a): its rows are the diagonal block's.
  const size_t all_edges = edges.size();
  edges.erase(std::remove_if(edges.begin(), edges.end(), [](const auto& e) { return e.first == e.second; }),
              edges.end());
  out.repeated = all_edges - edges.size();
  out.edge_start.assign(vertices + 1, 0);
  out.edge_to.resize(edges.size());
  for (const auto& e : edges) ++out.edge_start[e.first + 1];
  for (size_t j = 0; j < vertices; ++j) out.edge_start[j + 1] += out.edge_start[j];
  for (size_t k = 0; k < edges.size(); ++k) out.edge_to[k] = edges[k].second;  // sorted by (j, i)
  const auto n = static_cast<Eigen::Index>(d * vertices);
  out.matrix = Eigen::SparseMatrix<double>(n, n);
  const size_t nnz = vertices * static_cast<size_t>(d * (d + 1) / 2) + edges.size() * static_cast<size_t>(d * d);
  out.matrix.resizeNonZeros(static_cast<Eigen::Index>(nnz));
  auto* outer = out.matrix.outerIndexPtr();
  auto* inner = out.matrix.innerIndexPtr();
  Eigen::Index at = 0;
  for (size_t j = 0; j < vertices; ++j) {
    for (int c = 0; c < d; ++c) {
      outer[d * j + c] = static_cast<int>(at);
      for (int r = c; r < d; ++r) inner[at++] = static_cast<int>(d * j + r);
      for (int k = out.edge_start[j]; k < out.edge_start[j + 1]; ++k)
        for (int r = 0; r < d; ++r) inner[at++] = d * out.edge_to[k] + r;
    }
  }
  outer[n] = static_cast<int>(at);
  std::fill(out.matrix.valuePtr(), out.matrix.valuePtr() + nnz, 0.0);
  return out;
}

// MeanEdgeLength(mesh) from the graph's edges, for a mesh of the graph's faces: the same sum in
// the same order (an edge (a, a) adds 0), without sorting the half-edges again.
double MeanEdgeLength(const VertexGraphPattern& graph, const Mesh& mesh) {
  const size_t count = graph.edge_to.size() + graph.repeated;
  if (count == 0) return 0;
  double total = 0;
  for (size_t j = 0; j + 1 < graph.edge_start.size(); ++j)
    for (int k = graph.edge_start[j]; k < graph.edge_start[j + 1]; ++k)
      total += (mesh.vertices[j] - mesh.vertices[graph.edge_to[k]]).norm();
  return total / static_cast<double>(count);
}

}  // namespace

// ---- the low-band projection ------------------------------------------------------------------

struct DisplacementHighPass::Impl {
  bool active = false;
  size_t vertices = 0;
  SparseCholesky solver;
  SparseCholesky analysis;                // a copy of the solver's analysis, for TakeAnalysis
  std::vector<Eigen::Vector3d> normals;   // the anchor's, for the `normal` field; empty for `vector`
  std::shared_future<Status> factorised;  // the solver's numeric factorisation, on its own thread

  ~Impl() {
    if (factorised.valid()) factorised.wait();  // it writes `solver`
  }
};

DisplacementHighPass::DisplacementHighPass() : impl_(std::make_unique<Impl>()) {}
DisplacementHighPass::DisplacementHighPass(DisplacementHighPass&&) noexcept = default;
DisplacementHighPass& DisplacementHighPass::operator=(DisplacementHighPass&&) noexcept = default;
DisplacementHighPass::~DisplacementHighPass() = default;

StatusOr<DisplacementHighPass> DisplacementHighPass::Create(const Mesh& mesh, double wavelength_frac,
                                                            const std::string& field) {
  if (field != "normal" && field != "vector") {
    return InvalidInput("anchor_field: expected normal or vector, got '" + field + "'");
  }
  DisplacementHighPass filter;
  filter.impl_->vertices = mesh.vertices.size();
  if (!(wavelength_frac > 0)) return filter;
  // I + t L in the lower triangle, in the pattern of the `normal` motion's steps (one unknown per
  // vertex), whose analysis they can then share (TakeAnalysis).
  VertexGraphPattern pattern = BuildVertexGraphPattern(mesh, 1);
  const double edge = MeanEdgeLength(pattern, mesh);
  if (!(edge > 0)) return InvalidInput("enhancement: the mesh has no edge length");
  const double wavelength_edges = wavelength_frac * 2 * BoundingSphere(mesh.vertices).radius / edge;
  // On a regular triangulation of spacing h the umbrella operator is about -1.5 h^2 times the
  // Laplacian, so a wave of wavelength lambda (in edges) has eigenvalue 1.5 (2 pi / lambda)^2:
  // (I + t L)^-1 halves it where t = lambda^2 / (1.5 (2 pi)^2).
  const double t = wavelength_edges * wavelength_edges / (1.5 * 4 * M_PI * M_PI);
  std::vector<int> degree(mesh.vertices.size(), 0);
  for (size_t j = 0; j < mesh.vertices.size(); ++j) {
    for (int k = pattern.edge_start[j]; k < pattern.edge_start[j + 1]; ++k) {
      ++degree[j];
      ++degree[pattern.edge_to[k]];
    }
  }
  Eigen::SparseMatrix<double>& a = pattern.matrix;
  for (Eigen::Index j = 0; j < a.outerSize(); ++j) {
    const auto begin = a.outerIndexPtr()[j], end = a.outerIndexPtr()[j + 1];
    a.valuePtr()[begin] = 1 + t * static_cast<double>(degree[j]);  // the diagonal comes first
    for (auto k = begin + 1; k < end; ++k) a.valuePtr()[k] = -t;
  }
  Impl& impl = *filter.impl_;
  M23_RETURN_IF_ERROR(impl.solver.Analyze(a, "enhancement: the low-band filter"));
  M23_ASSIGN_OR_RETURN(impl.analysis, impl.solver.CopyAnalysis());  // before the factor: small
  // The numeric factorisation (3 to 4 s at a million vertices) on a thread of its own, which Apply
  // waits for: a step's assembly and factorisation, which need only the analysis, run beside it.
  impl.factorised = std::async(std::launch::async, [solver = &impl.solver, a = std::move(a)] {
                      return solver->Factorize(a, "enhancement: the low-band filter");
                    }).share();
  // The anchor's own geometric normals (ComputeVertexNormals' definition), not any it carries.
  if (field == "normal") impl.normals = VertexNormalsFromFaceNormals(mesh, FaceNormals(mesh));
  impl.active = true;
  return filter;
}

SparseCholesky DisplacementHighPass::TakeAnalysis() {
  return std::exchange(impl_->analysis, SparseCholesky());  // a moved-from solver has no state
}

Status DisplacementHighPass::Apply(const std::vector<Eigen::Vector3d>& anchor,
                                   std::vector<Eigen::Vector3d>* vertices) const {
  if (!impl_->active) return Status::Ok();
  M23_RETURN_IF_ERROR(impl_->factorised.get());
  const size_t n = impl_->vertices;
  if (anchor.size() != n || vertices->size() != n) {
    return InvalidInput("enhancement: the low-band filter was made for " + std::to_string(n) + " vertices");
  }
  const std::vector<Eigen::Vector3d>& normals = impl_->normals;
  const bool along_normals = !normals.empty();
  Eigen::MatrixXd d(static_cast<Eigen::Index>(n), along_normals ? 1 : 3);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d offset = (*vertices)[i] - anchor[i];
    if (along_normals) {
      d(static_cast<Eigen::Index>(i), 0) = normals[i].dot(offset);
    } else {
      d.row(static_cast<Eigen::Index>(i)) = offset.transpose();
    }
  }
  M23_ASSIGN_OR_RETURN(const Eigen::MatrixXd low, impl_->solver.Solve(d));
  for (size_t i = 0; i < n; ++i) {
    const auto row = static_cast<Eigen::Index>(i);
    (*vertices)[i] -=
        along_normals ? Eigen::Vector3d(low(row, 0) * normals[i]) : Eigen::Vector3d(low.row(row).transpose());
  }
  return Status::Ok();
}

// ---- the direct solver ------------------------------------------------------------------------

// The normal equations H delta = -g of one step, in the unknowns delta (d per vertex: 3 for free
// motion, 1 along the vertex normal), stored as H's lower triangle (VertexGraphPattern).
struct EnhancementFactorCache::Impl {
  std::vector<Eigen::Vector3i> faces;  // the connectivity the pattern was made for
  size_t vertices = 0;
  int dof = 0;
  VertexGraphPattern graph;  // H's pattern; its values are each step's
  SparseCholesky factor;
  bool built = false;

  bool Fits(const Mesh& mesh, int d) const {
    return built && d == dof && vertices == mesh.vertices.size() && faces == mesh.faces;
  }

  void Build(const Mesh& mesh, int d) {
    faces = mesh.faces;
    vertices = mesh.vertices.size();
    dof = d;
    built = true;
    graph = BuildVertexGraphPattern(mesh, d);
  }

  // The index in the value array of H's entry (d i + r, d j + c), i >= j (r >= c when i == j),
  // or -1 where the pattern has none (i and j not neighbours).
  Eigen::Index Entry(int i, int j, int r, int c) const {
    const Eigen::Index column = graph.matrix.outerIndexPtr()[dof * j + c];
    if (i == j) return column + (r - c);
    const auto& to = graph.edge_to;
    const auto begin = to.begin() + graph.edge_start[j], end = to.begin() + graph.edge_start[j + 1];
    const auto it = std::lower_bound(begin, end, i);
    if (it == end || *it != i) return -1;
    return column + (dof - c) + (it - begin) * dof + r;
  }
};

EnhancementFactorCache::EnhancementFactorCache() : impl_(std::make_unique<Impl>()) {}
EnhancementFactorCache::EnhancementFactorCache(EnhancementFactorCache&&) noexcept = default;
EnhancementFactorCache& EnhancementFactorCache::operator=(EnhancementFactorCache&&) noexcept = default;
EnhancementFactorCache::~EnhancementFactorCache() = default;

void EnhancementFactorCache::AdoptAnalysis(SparseCholesky analysis) {
  impl_->factor = std::move(analysis);
}

int EnhancementFactorCache::analyses() const {
  return impl_->factor.analyses();
}

namespace {

// Halvings of a direct step whose end raises the energy before the step is given up.
constexpr int kMaxStepHalvings = 8;

// One step by the normal equations, assembled from the residual blocks' own (automatic)
// Jacobians at the current positions. The energy is quadratic in the positions but for the
// orientation term, so the Gauss-Newton step is exact for the rest, as Ceres' one damped step is.
// What this saves at a million vertices is Ceres' problem, its preprocessing and a new symbolic
// analysis at every step (the pattern and CHOLMOD's ordering and supernodes are kept in `cache`
// while the connectivity stays). `for_each_block(visit, part, parts)` calls visit(cost, vertices)
// for the blocks of part `part` of `parts` (a cost functor of internal/enhancement_costs.h, and
// the vertices of its corners); the parts are assembled (and the energy evaluated) side by side,
// each into its own sums, added up in part order. D is the unknowns per vertex: 3, or 1 along
// its normal. Each block is evaluated on the stack with fixed-size matrices: nothing in the loop
// over millions of blocks allocates.
template <int D, typename ForEachBlock>
Status SolveDirect(Mesh& mesh, const ForEachBlock& for_each_block, int parts, EnhancementFactorCache* cache,
                   EnhancementStep* step) {
  auto& sys = cache->impl();
  const size_t nv = mesh.vertices.size();
  if (!sys.Fits(mesh, D)) sys.Build(mesh, D);
  const auto nnz = static_cast<size_t>(sys.graph.matrix.nonZeros());
  // The columns of a block's Jacobian that move vertex v: J_v (3 columns) times its basis B_v
  // (the identity, or the normal).
  using Basis = Eigen::Matrix<double, 3, D>;
  const auto basis = [&](int v) -> Basis {
    if constexpr (D == 1) {
      return mesh.normals[v];
    } else {
      return Basis::Identity();
    }
  };
  // What one part sums: the energy, and while assembling g and H's values (part 0 writes the
  // matrix's own, the others their own copies).
  struct Sums {
    double cost = 0;
    Status status = Status::Ok();
    Eigen::VectorXd gradient;
    std::vector<double> values;
  };
  // Runs part(k, sums[k]) for every part side by side; the parts' sums in part order.
  const auto in_parts = [&](const auto& part) {
    std::vector<Sums> sums(static_cast<size_t>(parts));
    cv::parallel_for_(cv::Range(0, parts), [&](const cv::Range& range) {
      for (int k = range.start; k < range.end; ++k) part(k, sums[k]);
    });
    return sums;
  };
  // Adds one block's residuals, gradient and Gauss-Newton Hessian (its lower triangle) to `sum`.
  const auto add_block = [&](Sums& sum, double* values, const auto& cost, const std::array<int, 3>& vertices) {
    using Cost = std::decay_t<decltype(cost)>;
    constexpr int kRows = Cost::kResiduals, kCorners = Cost::kCorners;
    Eigen::Matrix<double, kRows, 1> r;
    Eigen::Matrix<double, kRows, 3 * kCorners, Eigen::RowMajor> jacobian;  // as Linearize writes it
    const double* parameters[kCorners];
    for (int k = 0; k < kCorners; ++k) parameters[k] = mesh.vertices[vertices[k]].data();
    if (!costs::Linearize(cost, parameters, r.data(), jacobian.data())) {
      sum.status = Failed("enhancement: a residual block could not be evaluated");
      return;
    }
    sum.cost += 0.5 * r.squaredNorm();
    Eigen::Matrix<double, kRows, D> k_blocks[kCorners];
    for (int k = 0; k < kCorners; ++k) {
      k_blocks[k] = jacobian.template middleCols<3>(3 * k) * basis(vertices[k]);
      sum.gradient.template segment<D>(D * vertices[k]) += k_blocks[k].transpose() * r;
    }
    for (int a = 0; a < kCorners; ++a) {
      for (int b = 0; b < kCorners; ++b) {
        const int i = vertices[a], j = vertices[b];
        if (i < j) continue;                                                              // the lower triangle only
        const Eigen::Matrix<double, D, D> block = k_blocks[a].transpose() * k_blocks[b];  // rows of i, columns of j
        for (int c = 0; c < D; ++c) {
          for (int rr = (i == j ? c : 0); rr < D; ++rr) {
            const Eigen::Index at = sys.Entry(i, j, rr, c);
            if (at < 0) {
              sum.status = Failed("enhancement: a residual block joins vertices " + std::to_string(i) + " and " +
                                  std::to_string(j) + ", which share no edge");
              return;
            }
            values[at] += block(rr, c);
          }
        }
      }
    }
  };
  std::vector<Sums> sums = in_parts([&](int part, Sums& sum) {
    double* values = sys.graph.matrix.valuePtr();
    if (part > 0) {
      sum.values.assign(nnz, 0.0);
      values = sum.values.data();
    } else {
      std::fill(values, values + nnz, 0.0);
    }
    sum.gradient = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(D * nv));
    for_each_block(
        [&](const auto& cost, const std::array<int, 3>& vertices) {
          if (sum.status.ok()) add_block(sum, values, cost, vertices);
        },
        part, parts);
  });
  double* values = sys.graph.matrix.valuePtr();
  Eigen::VectorXd gradient = std::move(sums[0].gradient);
  double cost = sums[0].cost;
  for (int part = 0; part < parts; ++part) {
    M23_RETURN_IF_ERROR(sums[part].status);
    if (part == 0) continue;
    for (size_t k = 0; k < nnz; ++k) values[k] += sums[part].values[k];
    gradient += sums[part].gradient;
    cost += sums[part].cost;
  }
  sums.clear();
  // An unknown no block moves (a vertex no face uses, or a zero normal along which to move) has a
  // zero column (H = J^T J): it stays where it is.
  for (size_t v = 0; v < nv; ++v) {
    for (int c = 0; c < D; ++c) {
      double& diagonal = values[sys.Entry(static_cast<int>(v), static_cast<int>(v), c, c)];
      if (diagonal == 0) diagonal = 1;
    }
  }
  M23_RETURN_IF_ERROR(sys.factor.Factorize(sys.graph.matrix, "enhancement"));
  M23_ASSIGN_OR_RETURN(const Eigen::MatrixXd solved, sys.factor.Solve(-gradient));
  sys.factor.ReleaseFactor();
  const Eigen::VectorXd delta = solved.col(0);
  step->initial_cost = cost;
  // The energy is quadratic but for the orientation term's bilinear part, so the Gauss-Newton
  // step is taken whole when it lowers the energy evaluated at its end (as Ceres' one step is),
  // and halved until it does otherwise; a step that lowers nothing leaves the mesh as it was.
  // The blocks are made at the current positions and evaluated at the candidate's.
  std::vector<Eigen::Vector3d> candidate(nv);
  const auto energy_at = [&](double fraction) -> StatusOr<double> {
    for (size_t v = 0; v < nv; ++v)
      candidate[v] = mesh.vertices[v] + fraction * (basis(static_cast<int>(v)) * delta.template segment<D>(D * v));
    const std::vector<Sums> ends = in_parts([&](int part, Sums& sum) {
      for_each_block(
          [&](const auto& cost, const std::array<int, 3>& vertices) {
            using Cost = std::decay_t<decltype(cost)>;
            if (!sum.status.ok()) return;
            double residuals[Cost::kResiduals];
            const double* parameters[Cost::kCorners];
            for (int k = 0; k < Cost::kCorners; ++k) parameters[k] = candidate[vertices[k]].data();
            if (!costs::Residuals(cost, parameters, residuals)) {
              sum.status = Failed("enhancement: a residual block could not be evaluated");
              return;
            }
            for (double r : residuals) sum.cost += 0.5 * r * r;
          },
          part, parts);
    });
    double total = 0;
    for (const Sums& end : ends) {
      M23_RETURN_IF_ERROR(end.status);
      total += end.cost;
    }
    return total;
  };
  step->final_cost = cost;  // unless a fraction of the step lowers the energy, the mesh stays
  double fraction = 1;
  for (int halving = 0; halving <= kMaxStepHalvings; ++halving, fraction *= 0.5) {
    M23_ASSIGN_OR_RETURN(const double end_cost, energy_at(fraction));
    if (std::isfinite(end_cost) && end_cost <= cost) {
      step->final_cost = end_cost;
      mesh.vertices = candidate;
      break;
    }
  }
  step->usable = std::isfinite(step->final_cost);
  if (!step->usable) return Failed("enhancement: the direct solve gave a non-finite energy");
  return Status::Ok();
}

}  // namespace

// ---- one step ---------------------------------------------------------------------------------

StatusOr<EnhancementStep> EnhanceStep(const Mesh& current, const std::vector<Eigen::Vector3d>& anchor,
                                      const FaceTargets& targets, double position_weight,
                                      const EnhancementOptions& options, const DisplacementHighPass* high_pass,
                                      EnhancementFactorCache* cache, Mesh* out) {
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
  const bool along_normals = options.motion == "normal";
  const bool kept_edges = options.linear_solver == "direct" && cache && cache->impl().Fits(mesh, along_normals ? 1 : 3);
  const double scale = kept_edges ? MeanEdgeLength(cache->impl().graph, mesh) : MeanEdgeLength(mesh);
  const std::vector<double> face_areas = FaceAreas(mesh);
  double mean_face_area = 0;
  for (double a : face_areas) mean_face_area += a;
  mean_face_area /= static_cast<double>(nf);
  if (!(scale > 0) || !(mean_face_area > 0)) return InvalidInput("enhancement: the mesh has no area");
  std::vector<double> vertex_areas(nv, 0.0);
  for (size_t f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k) vertex_areas[mesh.faces[f][k]] += face_areas[f] / 3;

  // The step's residual blocks, the one definition of the energy both solvers read: those of part
  // `part` of `parts` (a share of the faces and a share of the vertices).
  const auto for_each_block = [&](const auto& visit, int part, int parts) {
    const auto share = [&](size_t n, int k) { return n * static_cast<size_t>(k) / static_cast<size_t>(parts); };
    for (size_t f = share(nf, part); f < share(nf, part + 1); ++f) {
      const double w = (targets.weights.empty() ? 1.0 : targets.weights[f]) * face_areas[f] / mean_face_area;
      if (!(w > 0)) continue;
      const auto& face = mesh.faces[f];
      const std::array<int, 3> corners{face[0], face[1], face[2]};
      visit(costs::FaceEdgesCost(targets.normals[f], w, scale), corners);
      if (options.orientation_weight > 0 && face_areas[f] > 0) {
        visit(costs::OrientationCost(targets.normals[f], face_areas[f], options.orientation_weight * w), corners);
      }
    }
    for (size_t i = share(nv, part); i < share(nv, part + 1); ++i) {
      if (!(vertex_areas[i] > 0)) continue;
      const double a = 2 * vertex_areas[i] / mean_face_area;
      visit(costs::AnchorCost(anchor[i], mesh.vertices[i], mesh.normals[i], position_weight * a,
                              options.tangential_weight * a, scale),
            std::array<int, 3>{static_cast<int>(i), 0, 0});
    }
  };

  const int threads =
      options.threads > 0 ? options.threads : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  EnhancementStep step;
  step.position_weight = position_weight;
  if (options.linear_solver == "direct") {
    EnhancementFactorCache local;
    // Each part beyond the first holds a copy of H's values: no more parts than cores.
    const int parts = std::min(threads, std::max(1, static_cast<int>(std::thread::hardware_concurrency())));
    EnhancementFactorCache* const sys = cache ? cache : &local;
    M23_RETURN_IF_ERROR(along_normals ? SolveDirect<1>(mesh, for_each_block, parts, sys, &step)
                                      : SolveDirect<3>(mesh, for_each_block, parts, sys, &step));
  } else {
    std::vector<double> x(3 * nv);
    for (size_t i = 0; i < nv; ++i)
      for (int k = 0; k < 3; ++k) x[3 * i + k] = mesh.vertices[i][k];
    ceres::Problem problem;
    for_each_block(
        [&](const auto& cost, const std::array<int, 3>& vertices) {
          std::vector<double*> blocks;
          for (int k = 0; k < std::decay_t<decltype(cost)>::kCorners; ++k) blocks.push_back(&x[3 * vertices[k]]);
          problem.AddResidualBlock(costs::AutoDiff(cost), nullptr, blocks);
        },
        0, 1);
    if (along_normals) {
      for (size_t i = 0; i < nv; ++i) {
        if (problem.HasParameterBlock(&x[3 * i]))
          problem.SetManifold(&x[3 * i], new costs::LineManifold(mesh.normals[i]));
      }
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
    solver.num_threads = threads;
    solver.logging_type = ceres::SILENT;
    ceres::Solver::Summary summary;
    ceres::Solve(solver, &problem, &summary);
    step.initial_cost = summary.initial_cost;
    step.final_cost = summary.final_cost;
    step.usable = summary.IsSolutionUsable() && summary.final_cost <= summary.initial_cost;
    if (!step.usable) return Failed("enhancement: the solve failed: " + summary.BriefReport());
    for (size_t i = 0; i < nv; ++i) mesh.vertices[i] = {x[3 * i], x[3 * i + 1], x[3 * i + 2]};
  }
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
  M23_ASSIGN_OR_RETURN(DisplacementHighPass high_pass,
                       DisplacementHighPass::Create(input, options.anchor_wavelength_frac, options.anchor_field));
  EnhancementFactorCache cache;
  cache.AdoptAnalysis(high_pass.TakeAnalysis());
  EnhancementResult result;
  result.mesh = input;
  result.mesh.face_normals.clear();
  if (!result.mesh.has_normals()) ComputeVertexNormals(&result.mesh);
  for (int k = 0; k < options.iterations; ++k) {
    Mesh next;
    M23_ASSIGN_OR_RETURN(EnhancementStep step,
                         EnhanceStep(result.mesh, input.vertices, targets, options.PositionWeightAt(k), options,
                                     &high_pass, &cache, &next));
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
