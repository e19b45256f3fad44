#include "reconstruct/alignment.h"

#include <chrono>
#include <cmath>
#include <opencv2/core/optim.hpp>
#include <opencv2/imgproc.hpp>

#include "core/logging.h"
#include "core/mesh.h"

namespace m23 {

Status AlignmentOptions::Check() const {
  if (!(initial_rot_deg > 0 && initial_rot_deg <= 90))
    return InvalidInput("initial_rot_deg: must be in (0, 90] degrees");
  if (!(initial_trans_frac > 0 && initial_trans_frac <= 1)) {
    return InvalidInput("initial_trans_frac: must be in (0, 1] object sizes");
  }
  if (!(sigma_deg > 0 && sigma_deg < 90)) return InvalidInput("sigma_deg: must be in (0, 90) degrees");
  if (coarsest_width < 32 || coarsest_width > 8192) {
    return InvalidInput("coarsest_width: must be in [32, 8192] pixels");
  }
  if (finest_level < 0 || finest_level > 16) return InvalidInput("finest_level: must be in [0, 16]");
  if (restarts < 0 || restarts > 100) return InvalidInput("restarts: must be in [0, 100]");
  if (max_evaluations < 50 || max_evaluations > 1000000) {
    return InvalidInput("max_evaluations: must be in [50, 1000000]");
  }
  if (!(map_blur_edges >= 0 && map_blur_edges <= 100)) return InvalidInput("map_blur_edges: must be in [0, 100]");
  if (!(depth_prior_weight >= 0) || !std::isfinite(depth_prior_weight)) {
    return InvalidInput("depth_prior_weight: must be >= 0 and finite");
  }
  if (!(min_initial_overlap > 0 && min_initial_overlap < 1))
    return InvalidInput("min_initial_overlap: must be in (0, 1)");
  if (mesh_normals != "smooth" && mesh_normals != "face") {
    return InvalidInput("mesh_normals: must be smooth or face, got '" + mesh_normals + "'");
  }
  return Status::Ok();
}

Json AlignmentResult::ToJson() const {
  return {{"energy", energy},
          {"initial_energy", initial_energy},
          {"overlap", overlap},
          {"evaluations", evaluations},
          {"seconds", seconds},
          {"usable", usable},
          {"cam_from_world", Rigid3dToJson(cam_from_world)}};
}

NormalMap BlurNormalMap(const NormalMap& map, double sigma_px) {
  if (sigma_px <= 0) return map;
  cv::Mat weight, normals;
  map.mask.convertTo(weight, CV_32F, 1.0 / 255);
  cv::GaussianBlur(map.normals, normals, cv::Size(), sigma_px);  // invalid pixels hold zeros
  cv::GaussianBlur(weight, weight, cv::Size(), sigma_px);
  NormalMap out;
  out.mask = map.mask.clone();
  out.normals = cv::Mat(map.normals.size(), CV_32FC3, cv::Scalar::all(0));
  for (int y = 0; y < normals.rows; ++y) {
    for (int x = 0; x < normals.cols; ++x) {
      if (!map.mask.at<uint8_t>(y, x)) continue;
      const cv::Vec3f n = normals.at<cv::Vec3f>(y, x);
      const double norm = cv::norm(n);
      if (norm > 1e-9 && weight.at<float>(y, x) > 0)
        out.normals.at<cv::Vec3f>(y, x) = n / norm;
      else
        out.mask.at<uint8_t>(y, x) = 0;
    }
  }
  return out;
}

NormalMap DownsampleNormalMap(const NormalMap& map) {
  const int w = map.normals.cols / 2, h = map.normals.rows / 2;
  NormalMap out;
  out.normals = cv::Mat(h, w, CV_32FC3, cv::Scalar::all(0));
  out.mask = cv::Mat(h, w, CV_8U, cv::Scalar(0));
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      cv::Vec3f sum(0, 0, 0);
      bool all = true;
      for (int dy = 0; dy < 2; ++dy)
        for (int dx = 0; dx < 2; ++dx) {
          all &= map.mask.at<uint8_t>(2 * y + dy, 2 * x + dx) != 0;
          sum += map.normals.at<cv::Vec3f>(2 * y + dy, 2 * x + dx);
        }
      const double norm = cv::norm(sum);
      if (!all || norm < 1e-6) continue;
      out.normals.at<cv::Vec3f>(y, x) = sum / norm;
      out.mask.at<uint8_t>(y, x) = 255;
    }
  }
  return out;
}

double AlignmentEnergy(const RayCaster& caster, const NormalMap& map, const CameraIntrinsics& intrinsics,
                       const Rigid3d& cam_from_world, double sigma_deg, double* overlap, bool face_normals) {
  const RenderedView view = caster.Render(intrinsics, cam_from_world);
  const cv::Mat& rendered = face_normals ? view.geometric_normals : view.normals;
  const double s = 1 - std::cos(sigma_deg * M_PI / 180);
  double cost = 0;
  int64_t both = 0, either = 0, map_pixels = 0;
  for (int y = 0; y < map.normals.rows; ++y) {
    const uint8_t* m = map.mask.ptr<uint8_t>(y);
    const uint8_t* r = view.mask.ptr<uint8_t>(y);
    const cv::Vec3f* a = map.normals.ptr<cv::Vec3f>(y);
    const cv::Vec3f* b = rendered.ptr<cv::Vec3f>(y);
    for (int x = 0; x < map.normals.cols; ++x) {
      map_pixels += m[x] != 0;
      if (!m[x] && !r[x]) continue;
      ++either;
      if (m[x] && r[x]) {
        ++both;
        const double d = 1 - a[x].dot(b[x]);
        cost += d / (d + s);
      }
    }
  }
  if (overlap) *overlap = map_pixels ? static_cast<double>(both) / static_cast<double>(map_pixels) : 0;
  if (either == 0) return 1.0;
  return (cost + static_cast<double>(either - both)) / static_cast<double>(either);
}

namespace {

// x = (omega_deg[3], t_frac[3]): the motion of the object about its centre, in units that make a
// unit step comparable in every coordinate.
class PoseEnergy : public cv::MinProblemSolver::Function {
 public:
  // The depth prior: weight ((z - z0) / depth_sigma)^2, z the centre's camera-frame depth.
  struct DepthPrior {
    double weight = 0, z0 = 0, sigma = 1;
  };
  PoseEnergy(const RayCaster& caster, const NormalMap& map, const CameraIntrinsics& intrinsics, const Rigid3d& base,
             const Eigen::Vector3d& center, double size, double sigma_deg, const DepthPrior& prior, bool face_normals)
      : caster_(caster),
        map_(map),
        intrinsics_(intrinsics),
        base_(base),
        center_(center),
        size_(size),
        sigma_deg_(sigma_deg),
        prior_(prior),
        face_normals_(face_normals) {}

  int getDims() const override { return 6; }
  double calc(const double* x) const override {
    ++evaluations_;
    const Rigid3d pose = Pose(x);
    const double dz = ((pose * center_).z() - prior_.z0) / prior_.sigma;
    return AlignmentEnergy(caster_, map_, intrinsics_, pose, sigma_deg_, nullptr, face_normals_) +
           prior_.weight * dz * dz;
  }

  Rigid3d Pose(const double* x) const {
    const Eigen::Quaterniond rotation = QuaternionFromAxisAngle(Eigen::Vector3d(x[0], x[1], x[2]) * (M_PI / 180));
    const Eigen::Vector3d t = Eigen::Vector3d(x[3], x[4], x[5]) * size_;
    return base_ * Rigid3d(rotation, center_ - rotation * center_ + t);
  }
  int evaluations() const { return evaluations_; }

 private:
  const RayCaster& caster_;
  const NormalMap& map_;
  const CameraIntrinsics& intrinsics_;
  Rigid3d base_;
  Eigen::Vector3d center_;
  double size_, sigma_deg_;
  DepthPrior prior_;
  bool face_normals_;
  mutable int evaluations_ = 0;
};

}  // namespace

StatusOr<AlignmentResult> AlignView(const RayCaster& caster, const NormalMap& map, const CameraIntrinsics& intrinsics,
                                    const Rigid3d& cam_from_world_init, const AlignmentOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
  M23_RETURN_IF_ERROR(intrinsics.Check());
  if (map.normals.cols != intrinsics.width || map.normals.rows != intrinsics.height) {
    return InvalidInput("alignment: the normal map is " + std::to_string(map.normals.cols) + "x" +
                        std::to_string(map.normals.rows) + " but the camera is " + std::to_string(intrinsics.width) +
                        "x" + std::to_string(intrinsics.height));
  }
  if (cv::countNonZero(map.mask) == 0) return InvalidInput("alignment: the normal map has no valid pixel");
  const auto start = std::chrono::steady_clock::now();
  auto log = GetLogger("reconstruct");
  const Sphere sphere = BoundingSphere(caster.mesh().vertices);
  const double size = 2 * sphere.radius;

  // The map low-passed to what the mesh can show: a Gaussian of map_blur_edges mean edge lengths
  // seen at the distance of the object's centre.
  const double depth = (cam_from_world_init * sphere.center).z();
  const double sigma_px =
      depth > 0 ? options.map_blur_edges * MeanEdgeLength(caster.mesh()) * intrinsics.fx / depth : 0.0;
  // The pyramid, finest first.
  std::vector<NormalMap> maps = {BlurNormalMap(map, sigma_px)};
  std::vector<CameraIntrinsics> cameras = {intrinsics};
  while (maps.back().normals.cols / 2 >= options.coarsest_width) {
    maps.push_back(DownsampleNormalMap(maps.back()));
    cameras.push_back(cameras.back().Scaled(0.5));
  }
  const int finest = std::min<int>(options.finest_level, static_cast<int>(maps.size()) - 1);

  AlignmentResult result;
  double overlap = 0;
  const bool face = options.mesh_normals == "face";
  result.initial_energy =
      AlignmentEnergy(caster, maps[finest], cameras[finest], cam_from_world_init, options.sigma_deg, &overlap, face);
  if (overlap < options.min_initial_overlap) {
    return InvalidInput("alignment: at the initial pose the mesh covers " + std::to_string(overlap * 100) +
                        "% of the map's pixels (at least " + std::to_string(options.min_initial_overlap * 100) +
                        "% needed): give a better initial pose");
  }

  Rigid3d best = cam_from_world_init;
  const PoseEnergy::DepthPrior prior{options.depth_prior_weight, (cam_from_world_init * sphere.center).z(),
                                     options.initial_trans_frac * size};
  // Step sizes: the expected error at the coarsest level, shrinking by half per level.
  double rot_step = options.initial_rot_deg, trans_step = options.initial_trans_frac;
  for (int level = static_cast<int>(maps.size()) - 1; level >= finest; --level) {
    cv::Ptr<PoseEnergy> energy = cv::makePtr<PoseEnergy>(caster, maps[level], cameras[level], best, sphere.center, size,
                                                         options.sigma_deg, prior, face);
    cv::Ptr<cv::DownhillSolver> solver = cv::DownhillSolver::create();
    solver->setFunction(energy);
    solver->setTermCriteria(
        cv::TermCriteria(cv::TermCriteria::MAX_ITER + cv::TermCriteria::EPS, options.max_evaluations, 1e-7));
    cv::Mat x = cv::Mat::zeros(1, 6, CV_64F);
    double value = energy->calc(x.ptr<double>());
    for (int run = 0; run <= options.restarts; ++run) {
      // Each restart: a simplex around the best point, half the size of the previous one.
      const double shrink = std::pow(0.5, run);
      const cv::Mat step = (cv::Mat_<double>(1, 6) << rot_step * shrink, rot_step * shrink, rot_step * shrink,
                            trans_step * shrink, trans_step * shrink, trans_step * shrink);
      solver->setInitStep(step);
      cv::Mat candidate = x.clone();
      const double v = solver->minimize(candidate);
      if (v < value) {
        value = v;
        x = candidate;
      }
    }
    best = energy->Pose(x.ptr<double>());
    result.evaluations += energy->evaluations();
    log->debug("align level {} ({}x{}): energy {:.5f}, {} evaluations", level, cameras[level].width,
               cameras[level].height, value, energy->evaluations());
    rot_step = std::max(0.5 * rot_step, 0.02);
    trans_step = std::max(0.5 * trans_step, 2e-4);
  }
  result.cam_from_world = best;
  result.energy =
      AlignmentEnergy(caster, maps[finest], cameras[finest], best, options.sigma_deg, &result.overlap, face);
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  result.usable = result.energy <= result.initial_energy && result.overlap >= options.min_initial_overlap;
  return result;
}

}  // namespace m23
