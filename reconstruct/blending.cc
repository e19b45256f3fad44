#include "reconstruct/blending.h"

#include <Eigen/IterativeLinearSolvers>
#include <Eigen/SparseCore>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>
#include <utility>

#include "core/logging.h"
#include "reconstruct/sparse_cholesky.h"

namespace m23 {
namespace {

// The blend's conjugate gradients: relative residual and iteration cap. 1e-8 is within 1e-5
// degree of the exact solution on every face of the 2,000,000-face armadillo, in fewer
// iterations than 1e-10 (the figures: docs/algorithms.md, Blending).
constexpr double kBlendTolerance = 1e-8;
constexpr int kBlendMaxIterations = 2000;

}  // namespace

Status BlendingOptions::Check() const {
  return CheckOptionFields(*this);
}

Json BlendResult::ToJson() const {
  return {{"faces", face_normals.size()}, {"solver_iterations", solver_iterations}, {"seen_faces", seen_faces},
          {"vertices", normals.size()},   {"seen_vertices", seen_vertices},         {"seconds", seconds}};
}

Status CheckAlignedViews(const std::vector<AlignedView>& views) {
  for (size_t v = 0; v < views.size(); ++v) {
    const AlignedView& view = views[v];
    if (view.map.normals.cols != view.intrinsics.width || view.map.normals.rows != view.intrinsics.height) {
      return InvalidInput("view " + std::to_string(v) + ": normal map and camera sizes differ");
    }
    if (view.map.mask.size() != view.map.normals.size()) {
      return InvalidInput("view " + std::to_string(v) + ": mask and normal map sizes differ");
    }
    if (!view.confidence.empty() && view.confidence.size() != view.map.normals.size()) {
      return InvalidInput("view " + std::to_string(v) + ": confidence and normal map sizes differ");
    }
  }
  return Status::Ok();
}

StatusOr<std::vector<std::vector<VertexSample>>> MapNormalsToVertices(const RayCaster& caster,
                                                                      const std::vector<AlignedView>& views,
                                                                      const BlendingOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
  const Mesh& mesh = caster.mesh();
  M23_RETURN_IF_ERROR(CheckAlignedViews(views));
  const double tolerance = options.visibility_tolerance * caster.mean_edge_length();
  std::vector<std::vector<VertexSample>> samples(mesh.vertices.size());
  for (size_t v = 0; v < views.size(); ++v) {
    const AlignedView& view = views[v];
    const RenderedView render = caster.Render(view.intrinsics, view.cam_from_world, /*shading=*/false);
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

namespace {

// Distance of every pixel to the nearest depth discontinuity of the render (a pixel with no hit,
// or whose 8-neighbour lies more than `step` deeper or shallower, or has no hit); 0 there.
cv::Mat DistanceToDiscontinuity(const cv::Mat& depth, double step) {
  cv::Mat smooth(depth.size(), CV_8U, cv::Scalar(255));
  cv::parallel_for_(cv::Range(0, depth.rows), [&](const cv::Range& rows) {
    for (int y = rows.start; y < rows.end; ++y) {
      for (int x = 0; x < depth.cols; ++x) {
        const float d = depth.at<float>(y, x);
        bool edge = !std::isfinite(d);
        for (int dy = -1; dy <= 1 && !edge; ++dy) {
          for (int dx = -1; dx <= 1 && !edge; ++dx) {
            const int yy = y + dy, xx = x + dx;
            if (yy < 0 || xx < 0 || yy >= depth.rows || xx >= depth.cols) continue;
            const float e = depth.at<float>(yy, xx);
            edge = !std::isfinite(e) || std::abs(e - d) > step;
          }
        }
        if (edge) smooth.at<uint8_t>(y, x) = 0;
      }
    }
  });
  cv::Mat distance;
  cv::distanceTransform(smooth, distance, cv::DIST_L2, 3);
  return distance;
}

// A usable stand-in for the normal of a face that has none (zero area): its corners' mean.
std::vector<Eigen::Vector3d> OwnFaceNormals(const RayCaster& caster) {
  const Mesh& mesh = caster.mesh();
  std::vector<Eigen::Vector3d> own = caster.face_normals();
  for (size_t f = 0; f < own.size(); ++f) {
    if (own[f].norm() > 0.5) continue;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    if (mesh.has_normals())
      for (int k = 0; k < 3; ++k) sum += mesh.normals[mesh.faces[f][k]];
    own[f] = sum.norm() > 1e-9 ? Eigen::Vector3d(sum.normalized()) : Eigen::Vector3d::UnitZ();
  }
  return own;
}

}  // namespace

StatusOr<FacePixels> CollectFacePixels(const RayCaster& caster, const AlignedView& view, const BlendingOptions& options,
                                       int max_per_face) {
  M23_RETURN_IF_ERROR(options.Check());
  M23_RETURN_IF_ERROR(CheckAlignedViews({view}));
  const Mesh& mesh = caster.mesh();
  const size_t nf = mesh.faces.size();
  const RenderedView render = caster.Render(view.intrinsics, view.cam_from_world, /*shading=*/false);
  cv::Mat border, occlusion;
  if (options.border_px > 0) cv::distanceTransform(view.map.mask, border, cv::DIST_L2, 3);
  if (options.occlusion_margin_px > 0) {
    occlusion = DistanceToDiscontinuity(render.depth, options.visibility_tolerance * caster.mean_edge_length());
  }
  const int width = render.triangle_id.cols, height = render.triangle_id.rows;
  // The weight of each pixel (0: not used), then the faces' rows.
  cv::Mat weights(height, width, CV_32F, cv::Scalar(0));
  FacePixels out;
  out.offsets.assign(nf + 1, 0);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const int f = render.triangle_id.at<int>(y, x);
      if (f < 0 || !view.map.mask.at<uint8_t>(y, x)) continue;
      if (options.occlusion_margin_px > 0 && occlusion.at<float>(y, x) <= options.occlusion_margin_px) continue;
      double w = 1;
      if (options.border_px > 0) w *= std::min(1.0, border.at<float>(y, x) / options.border_px);
      if (!view.confidence.empty()) w *= std::clamp<double>(view.confidence.at<float>(y, x), 0.0, 1.0);
      if (!(w > 0)) continue;
      weights.at<float>(y, x) = static_cast<float>(w);
      ++out.offsets[f + 1];
    }
  }
  // Keep every k-th pixel of a face that has more than max_per_face.
  std::vector<int> stride(nf, 1), seen(nf, 0);
  for (size_t f = 0; f < nf; ++f) {
    const size_t count = out.offsets[f + 1];
    if (max_per_face > 0 && count > static_cast<size_t>(max_per_face)) {
      stride[f] = static_cast<int>((count + max_per_face - 1) / max_per_face);
      out.offsets[f + 1] = (count + stride[f] - 1) / stride[f];
    }
  }
  for (size_t f = 0; f < nf; ++f) out.offsets[f + 1] += out.offsets[f];
  const size_t total = out.offsets[nf];
  out.pixel.resize(total);
  out.normal.resize(total);
  out.weight.resize(total);
  std::vector<size_t> next(out.offsets.begin(), out.offsets.end() - 1);
  const Eigen::Matrix3f world_from_cam = view.cam_from_world.RotationMatrix().transpose().cast<float>();
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const float w = weights.at<float>(y, x);
      if (!(w > 0)) continue;
      const int f = render.triangle_id.at<int>(y, x);
      if (seen[f]++ % stride[f] != 0) continue;
      const size_t i = next[f]++;
      const cv::Vec3f m = view.map.normals.at<cv::Vec3f>(y, x);
      out.pixel[i] = Eigen::Vector2f(static_cast<float>(x), static_cast<float>(y));
      out.normal[i] = world_from_cam * Eigen::Vector3f(m[0], m[1], m[2]);
      out.weight[i] = w;
    }
  }
  const std::vector<Eigen::Vector3d>& face_normals = caster.face_normals();
  const Eigen::Matrix3d rotation = view.cam_from_world.RotationMatrix();
  // Only where a face has pixels (what its readers look at): at 2,000,000 faces the others were
  // 0.07 s of each view's 0.17 s.
  out.face_cosine.assign(nf, std::numeric_limits<float>::quiet_NaN());
  for (size_t f = 0; f < nf; ++f) {
    if (out.offsets[f + 1] == out.offsets[f]) continue;
    const auto& face = mesh.faces[f];
    const Eigen::Vector3d centroid =
        view.cam_from_world * ((mesh.vertices[face[0]] + mesh.vertices[face[1]] + mesh.vertices[face[2]]) / 3);
    out.face_cosine[f] = static_cast<float>(-centroid.normalized().dot(rotation * face_normals[f]));
  }
  return out;
}

StatusOr<FaceSampleTable> MapNormalsToFaces(const RayCaster& caster, const std::vector<AlignedView>& views,
                                            const BlendingOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
  M23_RETURN_IF_ERROR(CheckAlignedViews(views));
  const size_t nf = caster.mesh().faces.size();
  std::vector<std::pair<int, FaceSample>> found;
  for (size_t v = 0; v < views.size(); ++v) {
    M23_ASSIGN_OR_RETURN(const FacePixels pixels, CollectFacePixels(caster, views[v], options));
    for (size_t f = 0; f < nf; ++f) {
      const size_t begin = pixels.offsets[f], end = pixels.offsets[f + 1];
      if (begin == end || !(pixels.face_cosine[f] >= options.min_cosine)) continue;
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      double weight_sum = 0;
      for (size_t i = begin; i < end; ++i) {
        sum += pixels.weight[i] * pixels.normal[i].cast<double>();
        weight_sum += pixels.weight[i];
      }
      if (sum.norm() < 1e-12) continue;
      const auto count = static_cast<int>(end - begin);
      FaceSample sample;
      sample.view = static_cast<int>(v);
      sample.normal = sum.normalized();
      sample.pixels = count;
      sample.weight = pixels.face_cosine[f] * (weight_sum / count) * std::min(1.0, count / options.full_weight_pixels);
      found.emplace_back(static_cast<int>(f), sample);
    }
  }
  // Counting sort by face; within a face the views stay in order.
  FaceSampleTable table;
  table.offsets.assign(nf + 1, 0);
  for (const auto& [f, s] : found) ++table.offsets[f + 1];
  for (size_t f = 0; f < nf; ++f) table.offsets[f + 1] += table.offsets[f];
  table.samples.resize(found.size());
  std::vector<size_t> next(table.offsets.begin(), table.offsets.end() - 1);
  for (const auto& [f, s] : found) table.samples[next[f]++] = s;
  return table;
}

StatusOr<std::vector<std::vector<Eigen::Vector3f>>> OtherViewsFaceNormals(const RayCaster& caster,
                                                                          const std::vector<AlignedView>& views,
                                                                          const BlendingOptions& options) {
  M23_ASSIGN_OR_RETURN(const FaceSampleTable table, MapNormalsToFaces(caster, views, options));
  const std::vector<Eigen::Vector3d>& own = caster.face_normals();
  const size_t nf = own.size();
  std::vector<std::vector<Eigen::Vector3f>> shown(views.size());
  for (size_t v = 0; v < views.size(); ++v) {
    shown[v].resize(nf);
    for (size_t f = 0; f < nf; ++f) {
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      for (size_t i = table.Begin(f); i < table.End(f); ++i) {
        const FaceSample& sample = table.samples[i];
        if (sample.view != static_cast<int>(v)) sum += sample.weight * sample.normal;
      }
      shown[v][f] = (sum.norm() > 1e-12 ? Eigen::Vector3d(sum.normalized()) : own[f]).cast<float>();
    }
  }
  return shown;
}

namespace {

// The blend's system on `mesh`'s faces: a diagonal entry per face and the four entries of each
// adjacent pair, in the order the blend adds its terms (so the sums are the same as when the
// matrix was assembled from triplets in that order).
void MakeBlendingTopology(const Mesh& mesh, BlendingTopology* topology) {
  const auto n = static_cast<int>(mesh.faces.size());
  topology->faces = mesh.faces;
  topology->pairs = AdjacentFacePairs(mesh);
  std::vector<Eigen::Triplet<double>> triplets;
  triplets.reserve(static_cast<size_t>(n) + 4 * topology->pairs.size());
  for (int f = 0; f < n; ++f) triplets.emplace_back(f, f, 1.0);
  for (const auto& [f, g] : topology->pairs) {
    triplets.emplace_back(f, g, 1.0);
    triplets.emplace_back(g, f, 1.0);
  }
  Eigen::SparseMatrix<double>& a = topology->pattern;
  a.resize(n, n);
  a.setFromTriplets(triplets.begin(), triplets.end());
  const auto entry = [&](int row, int col) -> Eigen::Index {
    const int* begin = a.innerIndexPtr() + a.outerIndexPtr()[col];
    const int* end = a.innerIndexPtr() + a.outerIndexPtr()[col + 1];
    return a.outerIndexPtr()[col] + (std::lower_bound(begin, end, row) - begin);
  };
  topology->diagonal.resize(static_cast<size_t>(n));
  for (int f = 0; f < n; ++f) topology->diagonal[f] = entry(f, f);
  topology->pair_entries.resize(topology->pairs.size());
  for (size_t p = 0; p < topology->pairs.size(); ++p) {
    const auto [f, g] = topology->pairs[p];
    topology->pair_entries[p] = {entry(f, g), entry(g, f)};
  }
}

}  // namespace

StatusOr<BlendResult> BlendNormals(const RayCaster& caster, const std::vector<AlignedView>& views,
                                   const BlendingOptions& options, const std::vector<Eigen::Vector3d>* fold_prior,
                                   const std::vector<Eigen::Vector3d>* initial, BlendingTopology* topology) {
  const auto start = std::chrono::steady_clock::now();
  M23_ASSIGN_OR_RETURN(const FaceSampleTable table, MapNormalsToFaces(caster, views, options));
  const Mesh& mesh = caster.mesh();
  const int n = static_cast<int>(mesh.faces.size());
  std::vector<Eigen::Vector3d> own = OwnFaceNormals(caster);
  if (initial && initial->size() != own.size()) {
    return InvalidInput("blending: " + std::to_string(initial->size()) + " initial normals for " +
                        std::to_string(own.size()) + " faces");
  }
  if (fold_prior) {
    if (fold_prior->size() != own.size()) {
      return InvalidInput("blending: " + std::to_string(fold_prior->size()) + " prior normals for " +
                          std::to_string(own.size()) + " faces");
    }
    // A face turned more than 90 degrees from its prior is folded over: what it falls back on
    // where no map sees it is the prior's normal, not its own, which would keep the fold.
    for (size_t f = 0; f < own.size(); ++f) {
      if (own[f].dot((*fold_prior)[f]) < 0) own[f] = (*fold_prior)[f];
    }
  }
  BlendingTopology local;
  BlendingTopology& system = topology ? *topology : local;
  if (system.faces != mesh.faces) MakeBlendingTopology(mesh, &system);
  Eigen::SparseMatrix<double>& a = system.pattern;
  double* values = a.valuePtr();
  std::fill(values, values + a.nonZeros(), 0.0);
  Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(n, 3);
  BlendResult result;
  result.views_per_face.assign(n, 0);
  for (int f = 0; f < n; ++f) {
    double w_total = options.regularization;
    Eigen::Vector3d b = options.regularization * own[f];
    for (size_t k = table.Begin(f); k < table.End(f); ++k) {
      w_total += table.samples[k].weight;
      b += table.samples[k].weight * table.samples[k].normal;
    }
    result.views_per_face[f] = static_cast<int>(table.End(f) - table.Begin(f));
    if (result.views_per_face[f] == 0) {
      w_total += options.unseen_weight;
      b += options.unseen_weight * own[f];
    } else {
      ++result.seen_faces;
    }
    values[system.diagonal[f]] += w_total;
    rhs.row(f) += b.transpose();
  }
  // Gradient terms: per view that sees both faces, its own difference; the mesh's where none does.
  for (size_t p = 0; p < system.pairs.size(); ++p) {
    const auto [f, g] = system.pairs[p];
    double w_sum = 0;
    Eigen::Vector3d d = Eigen::Vector3d::Zero();
    for (size_t i = table.Begin(f); i < table.End(f); ++i) {
      for (size_t j = table.Begin(g); j < table.End(g); ++j) {
        const FaceSample& sa = table.samples[i];
        const FaceSample& sb = table.samples[j];
        if (sa.view != sb.view) continue;
        const double w = options.edge_weight * std::min(sa.weight, sb.weight);
        w_sum += w;
        d += w * (sa.normal - sb.normal);
      }
    }
    if (w_sum == 0) {
      w_sum = options.unseen_weight;
      d = options.unseen_weight * (own[f] - own[g]);
    }
    values[system.diagonal[f]] += w_sum;
    values[system.diagonal[g]] += w_sum;
    values[system.pair_entries[p][0]] -= w_sum;
    values[system.pair_entries[p][1]] -= w_sum;
    rhs.row(f) += d.transpose();
    rhs.row(g) -= d.transpose();
  }
  // Conjugate gradients (diagonal preconditioner) from `initial` or the mesh's own normals: the
  // system is strongly diagonal (each seen face's sample weights), so about 30 iterations meet
  // kBlendTolerance where a factorisation of 2,000,000 faces takes 9 s (docs/algorithms.md,
  // Blending). A solve that does not converge falls back to the sparse Cholesky.
  Eigen::MatrixXd x(n, 3);
  for (int f = 0; f < n; ++f) x.row(f) = (initial ? (*initial)[f] : own[f]).transpose();
  // The three columns are independent solves of one matrix, run side by side (Eigen's own
  // solve of a matrix right-hand side runs them one after another, the same iterations each).
  std::array<int, 3> iterations{};
  std::array<double, 3> errors{};
  std::array<bool, 3> converged{};
  cv::parallel_for_(cv::Range(0, 3), [&](const cv::Range& columns) {
    for (int c = columns.start; c < columns.end; ++c) {
      Eigen::ConjugateGradient<Eigen::SparseMatrix<double>, Eigen::Lower | Eigen::Upper> cg;
      cg.setTolerance(kBlendTolerance);
      cg.setMaxIterations(kBlendMaxIterations);
      cg.compute(a);
      const Eigen::VectorXd column = cg.solveWithGuess(rhs.col(c), x.col(c));
      x.col(c) = column;
      iterations[c] = static_cast<int>(cg.iterations());
      errors[c] = cg.error();
      converged[c] = cg.info() == Eigen::Success;
    }
  });
  result.solver_iterations = *std::max_element(iterations.begin(), iterations.end());
  if (!converged[0] || !converged[1] || !converged[2] || !x.allFinite()) {
    GetLogger("reconstruct")
        ->warn("blend: conjugate gradients did not converge in {} iterations (error {:.2g}); factorising instead",
               result.solver_iterations, *std::max_element(errors.begin(), errors.end()));
    SparseCholesky solver;
    M23_RETURN_IF_ERROR(solver.Factorize(a, "blending"));
    M23_ASSIGN_OR_RETURN(x, solver.Solve(rhs));
    result.solver_iterations = -1;
  }
  result.face_normals.resize(n);
  for (int f = 0; f < n; ++f) {
    const Eigen::Vector3d v = x.row(f).transpose();
    result.face_normals[f] = v.norm() > 1e-12 ? Eigen::Vector3d(v.normalized()) : own[f];
  }
  result.normals = VertexNormalsFromFaceNormals(mesh, result.face_normals);
  result.views_per_vertex.assign(mesh.vertices.size(), 0);
  for (int f = 0; f < n; ++f)
    for (int k = 0; k < 3; ++k) {
      int& views_seen = result.views_per_vertex[mesh.faces[f][k]];
      views_seen = std::max(views_seen, result.views_per_face[f]);
    }
  for (int c : result.views_per_vertex) result.seen_vertices += c > 0;
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  GetLogger("reconstruct")
      ->info("blend: {} of {} faces seen by {} views, {} solver iterations, {:.2f} s", result.seen_faces, n,
             views.size(), result.solver_iterations, result.seconds);
  return result;
}

}  // namespace m23
