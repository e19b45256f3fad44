#include "reconstruct/evaluation.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "core/geometry.h"
#include "core/image_io.h"
#include "core/raycaster.h"

namespace m23 {

Status EvaluationOptions::Check() const {
  if (samples < 1000 || samples > 50000000) {
    return InvalidInput("samples: must be in [1000, 50000000] per surface, got " + std::to_string(samples));
  }
  return Status::Ok();
}

Json EvaluationResult::ToJson() const {
  return {{"rms_over_radius", rms_over_radius},
          {"mean_over_radius", mean_over_radius},
          {"p95_over_radius", p95_over_radius},
          {"hausdorff_over_radius", hausdorff_over_radius},
          {"normal_mean_deg", normal_mean_deg},
          {"normal_median_deg", normal_median_deg},
          {"radius", radius},
          {"samples_per_surface", samples}};
}

namespace {

// Distances and normal angles from samples of `from` to the surface of `to`.
void OneWay(const Mesh& from, const RayCaster& to, const std::vector<Eigen::Vector3d>& to_face_normals, int count,
            uint64_t seed, std::vector<double>* distances, std::vector<double>* angles) {
  const SurfaceSamples samples = SampleSurface(from, count, seed);
  const std::vector<Eigen::Vector3d> from_normals = FaceNormals(from);
  const std::vector<ClosestPoint> closest = to.ClosestPoints(samples.points);
  for (size_t i = 0; i < closest.size(); ++i) {
    distances->push_back((closest[i].point - samples.points[i]).norm());
    angles->push_back(AngleBetweenDeg(from_normals[samples.face[i]], to_face_normals[closest[i].triangle]));
  }
}

double Percentile(std::vector<double> values, double fraction) {
  if (values.empty()) return 0;
  const size_t k = std::min(values.size() - 1, static_cast<size_t>(fraction * static_cast<double>(values.size())));
  std::nth_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(k), values.end());
  return values[k];
}

// A copy without degenerate faces: query structures must not see them.
Mesh Cleaned(const Mesh& mesh) {
  Mesh copy = mesh;
  RemoveDegenerateFaces(&copy);
  return copy;
}

}  // namespace

StatusOr<EvaluationResult> EvaluateMesh(const Mesh& mesh_in, const Mesh& truth_in, const EvaluationOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
  M23_RETURN_IF_ERROR(ValidateMesh(mesh_in, "evaluated mesh"));
  M23_RETURN_IF_ERROR(ValidateMesh(truth_in, "truth mesh"));
  const Mesh mesh = Cleaned(mesh_in), truth = Cleaned(truth_in);
  if (mesh.faces.empty()) return InvalidInput("evaluated mesh: every face is degenerate");
  if (truth.faces.empty()) return InvalidInput("truth mesh: every face is degenerate");
  M23_ASSIGN_OR_RETURN(auto mesh_caster, RayCaster::Create(mesh));
  M23_ASSIGN_OR_RETURN(auto truth_caster, RayCaster::Create(truth));

  std::vector<double> distances, angles;
  OneWay(mesh, *truth_caster, FaceNormals(truth), options.samples, options.seed, &distances, &angles);
  OneWay(truth, *mesh_caster, FaceNormals(mesh), options.samples, options.seed + 1, &distances, &angles);

  EvaluationResult result;
  result.radius = BoundingSphere(truth.vertices).radius;
  result.samples = options.samples;
  double sum = 0, sum2 = 0, max = 0;
  for (double d : distances) {
    sum += d;
    sum2 += d * d;
    max = std::max(max, d);
  }
  const double n = static_cast<double>(distances.size());
  result.mean_over_radius = sum / n / result.radius;
  result.rms_over_radius = std::sqrt(sum2 / n) / result.radius;
  result.p95_over_radius = Percentile(distances, 0.95) / result.radius;
  result.hausdorff_over_radius = max / result.radius;
  double angle_sum = 0;
  for (double a : angles) angle_sum += a;
  result.normal_mean_deg = angle_sum / static_cast<double>(angles.size());
  result.normal_median_deg = Percentile(angles, 0.5);
  return result;
}

StatusOr<std::vector<double>> VertexDistances(const Mesh& mesh, const Mesh& truth) {
  M23_ASSIGN_OR_RETURN(auto caster, RayCaster::Create(Cleaned(truth)));
  const std::vector<ClosestPoint> closest = caster->ClosestPoints(mesh.vertices);
  std::vector<double> distances(mesh.vertices.size());
  for (size_t i = 0; i < closest.size(); ++i) distances[i] = (closest[i].point - mesh.vertices[i]).norm();
  return distances;
}

Json SeenSplit::ToJson() const {
  return {{"seen_rms_over_radius", seen_rms_over_radius},
          {"unseen_rms_over_radius", unseen_rms_over_radius},
          {"unseen_vertex_fraction", unseen_vertex_fraction},
          {"unseen_share_of_squares", unseen_share_of_squares}};
}

StatusOr<std::vector<bool>> SeenTruthVertices(const Mesh& truth, const Mesh& reference,
                                              const std::vector<int>& views_per_face) {
  if (views_per_face.size() != reference.faces.size()) {
    return InvalidInput("seen split: " + std::to_string(views_per_face.size()) + " view counts for " +
                        std::to_string(reference.faces.size()) + " faces of the reference mesh");
  }
  // The reference's unseen [0] and seen [1] faces as two meshes: a truth vertex belongs to the
  // nearer.
  Mesh parts[2];
  for (Mesh& part : parts) part.vertices = reference.vertices;
  for (size_t f = 0; f < reference.faces.size(); ++f) parts[views_per_face[f] > 0].faces.push_back(reference.faces[f]);
  std::vector<double> to_part[2];
  for (int k = 0; k < 2; ++k) {
    RemoveDegenerateFaces(&parts[k]);
    if (parts[k].faces.empty()) continue;
    M23_ASSIGN_OR_RETURN(to_part[k], VertexDistances(truth, parts[k]));
  }
  std::vector<bool> seen(truth.vertices.size());
  for (size_t i = 0; i < seen.size(); ++i)
    seen[i] = to_part[0].empty() || (!to_part[1].empty() && to_part[1][i] <= to_part[0][i]);
  return seen;
}

StatusOr<SeenSplit> SplitErrorBySeen(const Mesh& mesh, const Mesh& truth, const std::vector<bool>& seen) {
  if (truth.vertices.empty()) return InvalidInput("seen split: the truth has no vertices");
  if (seen.size() != truth.vertices.size()) {
    return InvalidInput("seen split: " + std::to_string(seen.size()) + " labels for " +
                        std::to_string(truth.vertices.size()) + " vertices of the truth");
  }
  M23_ASSIGN_OR_RETURN(const std::vector<double> errors, VertexDistances(truth, mesh));
  double sum2[2] = {0, 0};
  size_t count[2] = {0, 0};
  for (size_t i = 0; i < errors.size(); ++i) {
    sum2[seen[i]] += errors[i] * errors[i];
    ++count[seen[i]];
  }
  const double radius = BoundingSphere(truth.vertices).radius;
  SeenSplit split;
  for (int k = 0; k < 2; ++k) {
    const double rms = count[k] ? std::sqrt(sum2[k] / static_cast<double>(count[k])) / radius : 0.0;
    (k ? split.seen_rms_over_radius : split.unseen_rms_over_radius) = rms;
  }
  split.unseen_vertex_fraction = static_cast<double>(count[0]) / static_cast<double>(errors.size());
  split.unseen_share_of_squares = sum2[0] + sum2[1] > 0 ? sum2[0] / (sum2[0] + sum2[1]) : 0.0;
  return split;
}

Status WriteErrorHeatmap(const std::filesystem::path& path, const Mesh& mesh, const std::vector<double>& vertex_errors,
                         double saturation, int width, int height) {
  if (vertex_errors.size() != mesh.vertices.size()) {
    return InvalidInput("heatmap: " + std::to_string(vertex_errors.size()) + " errors for " +
                        std::to_string(mesh.vertices.size()) + " vertices");
  }
  if (!(saturation > 0)) return InvalidInput("heatmap: saturation must be positive");
  M23_ASSIGN_OR_RETURN(auto caster, RayCaster::Create(mesh));
  const Sphere sphere = BoundingSphere(mesh.vertices);
  CameraIntrinsics k = CameraIntrinsics::FromFieldOfView(width, height, 30.0);
  const double distance = sphere.radius / std::sin(0.9 * std::atan(0.5 * std::min(width / k.fx, height / k.fy)));
  const Rigid3d cam_from_world =
      LookAt(sphere.center + distance * Eigen::Vector3d::UnitZ(), sphere.center, Eigen::Vector3d::UnitY());
  const RenderedView view = caster->Render(k, cam_from_world);

  // Error per pixel (interpolated from the vertices) mapped through a blue-to-red colour map.
  cv::Mat level(height, width, CV_8U, cv::Scalar(0));
  cv::Mat shade(height, width, CV_32F, cv::Scalar(0));
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const int f = view.triangle_id.at<int>(y, x);
      if (f < 0) continue;
      const auto& face = mesh.faces[f];
      const cv::Vec2f b = view.barycentric.at<cv::Vec2f>(y, x);
      const double error =
          (1 - b[0] - b[1]) * vertex_errors[face[0]] + b[0] * vertex_errors[face[1]] + b[1] * vertex_errors[face[2]];
      level.at<uint8_t>(y, x) = static_cast<uint8_t>(std::lround(255 * std::clamp(error / saturation, 0.0, 1.0)));
      shade.at<float>(y, x) = 0.35f + 0.65f * std::abs(view.geometric_normals.at<cv::Vec3f>(y, x)[2]);
    }
  }
  cv::Mat colour;
  cv::applyColorMap(level, colour, cv::COLORMAP_JET);
  cv::Mat out(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      if (!view.mask.at<uint8_t>(y, x)) continue;
      out.at<cv::Vec3b>(y, x) = colour.at<cv::Vec3b>(y, x) * shade.at<float>(y, x);
    }
  }
  return WriteImage(path, out);
}

}  // namespace m23
