#include "reconstruct/alignment.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <opencv2/core/optim.hpp>
#include <opencv2/imgproc.hpp>

#include "core/check.h"
#include "core/logging.h"
#include "core/mesh.h"

namespace m23 {

Status AlignmentOptions::Check() const {
  return CheckOptionFields(*this);
}

Json AlignmentResult::ToJson() const {
  return {{"energy", energy},
          {"initial_energy", initial_energy},
          {"overlap", overlap},
          {"evaluations", evaluations},
          {"rays", rays},
          {"seconds", seconds},
          {"usable", usable},
          {"reason", reason},
          {"cam_from_world", Rigid3dToJson(cam_from_world)}};
}

NormalMap BlurNormalMap(const NormalMap& map, double sigma_px, const CameraIntrinsics* surface_weights) {
  if (sigma_px <= 0) return map;
  cv::Mat weight, weighted = map.normals;  // invalid pixels hold zeros (and keep them)
  map.mask.convertTo(weight, CV_32F, 1.0 / 255);
  if (surface_weights != nullptr) {
    // Each pixel by the surface area it shows (up to the depth's square, nearly constant within
    // the kernel): 1 / cos of the angle between its normal and the direction to the camera. A
    // cosine below kMinCosine (a grazing pixel, or one that noise turned away) counts as that.
    constexpr double kMinCosine = 0.1;
    M23_CHECK(surface_weights->width == map.normals.cols && surface_weights->height == map.normals.rows);
    const std::vector<Eigen::Vector3d> rays = surface_weights->PixelRays();
    weighted = map.normals.clone();
    for (int y = 0; y < weighted.rows; ++y) {
      cv::Vec3f* n = weighted.ptr<cv::Vec3f>(y);
      for (int x = 0; x < weighted.cols; ++x) {
        const Eigen::Vector3d& ray = rays[static_cast<size_t>(y) * weighted.cols + x];
        const double cosine = -(n[x][0] * ray.x() + n[x][1] * ray.y() + n[x][2] * ray.z()) / ray.norm();
        n[x] *= static_cast<float>(1.0 / std::max(cosine, kMinCosine));
      }
    }
  }
  cv::Mat normals;
  cv::GaussianBlur(weighted, normals, cv::Size(), sigma_px);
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
                       const Rigid3d& cam_from_world, double sigma_deg, const EnergyRender& render,
                       EnergyStats* stats) {
  EnergyStats seen;
  const int pixel_step = render.lean ? std::max(render.pixel_step, 1) : 1;
  // Buffers reused between the many evaluations of an alignment.
  thread_local cv::Mat rendered, rendered_mask;
  // The pixels the mesh may cover; outside them only the map's pixels count (each costs 1).
  PixelSpans spans = cv::Rect(0, 0, intrinsics.width, intrinsics.height);
  if (render.lean) {
    if (render.bounded) spans = caster.ImageSpans(intrinsics, cam_from_world);
    const int64_t cast = caster.RenderNormals(intrinsics, cam_from_world, spans, render.face_normals, &rendered,
                                              &rendered_mask, pixel_step, render.packets, render.shown_face_normals);
    seen.rays = cast;
  } else {
    const RenderedView view = caster.Render(intrinsics, cam_from_world);
    rendered = render.face_normals ? view.geometric_normals : view.normals;
    rendered_mask = view.mask;
    if (caster.CameraInRange(cam_from_world)) seen.rays = static_cast<int64_t>(intrinsics.width) * intrinsics.height;
  }
  int64_t map_pixels = 0;  // of the subsample, in the whole image
  if (pixel_step == 1) {
    map_pixels = cv::countNonZero(map.mask);
  } else {
    for (int y = 0; y < map.mask.rows; ++y) {
      const uint8_t* m = map.mask.ptr<uint8_t>(y);
      for (int x = SubsampleStart(0, y, pixel_step); x < map.mask.cols; x += pixel_step) map_pixels += m[x] != 0;
    }
  }
  const double s = 1 - std::cos(sigma_deg * M_PI / 180);
  double cost = 0;
  int64_t both = 0, either = 0, map_in_spans = 0;
  const int row_end = std::min(spans.y0 + static_cast<int>(spans.rows.size()), map.normals.rows);
  for (int y = std::max(spans.y0, 0); y < row_end; ++y) {
    const uint8_t* m = map.mask.ptr<uint8_t>(y);
    const uint8_t* r = rendered_mask.ptr<uint8_t>(y);
    const cv::Vec3f* a = map.normals.ptr<cv::Vec3f>(y);
    const cv::Vec3f* b = rendered.ptr<cv::Vec3f>(y);
    const cv::Range span = spans.rows[y - spans.y0];
    const int begin = std::max(span.start, 0), end = std::min(span.end, map.normals.cols);
    for (int x = SubsampleStart(begin, y, pixel_step); x < end; x += pixel_step) {
      map_in_spans += m[x] != 0;
      if (!m[x] && !r[x]) continue;
      ++either;
      if (m[x] && r[x]) {
        ++both;
        const double d = 1 - a[x].dot(b[x]);
        cost += d / (d + s);
      }
    }
  }
  either += map_pixels - map_in_spans;
  seen.overlap = map_pixels ? static_cast<double>(both) / static_cast<double>(map_pixels) : 0;
  if (stats) *stats = seen;
  if (either == 0) return 1.0;
  return (cost + static_cast<double>(either - both)) / static_cast<double>(either);
}

namespace {

// The object motion of a parameter vector x = (omega_deg[3], t[3]) about the centre c,
// x -> R(omega)(x - c) + c + t trans_unit: units that make a unit step comparable in every
// coordinate (trans_unit is the translation expected per degree of rotation error), so that one
// tolerance on the simplex's extent serves both.
Rigid3d ObjectMotion(const double* x, const Eigen::Vector3d& center, double trans_unit) {
  const Eigen::Quaterniond rotation = QuaternionFromAxisAngle(Eigen::Vector3d(x[0], x[1], x[2]) * (M_PI / 180));
  const Eigen::Vector3d t = Eigen::Vector3d(x[3], x[4], x[5]) * trans_unit;
  return Rigid3d(rotation, center - rotation * center + t);
}

// One view at one pyramid level: its map, camera, and pose before the motion being optimised.
struct LevelView {
  const NormalMap* map = nullptr;
  const CameraIntrinsics* camera = nullptr;
  Rigid3d base;
  double z0 = 0;       // the depth prior's reference: the centre's camera-frame depth at the start
  int pixel_step = 1;  // 1/pixel_step of the pixels scored (AlignmentEnergy)
  const std::vector<Eigen::Vector3f>* shown_face_normals = nullptr;
};

// The mean of the views' energies at poses base_v * motion(x), plus the depth prior
// weight ((z_v - z0_v) / sigma)^2 averaged over the views, times `scale` (which sets the spread of
// energies at which Nelder-Mead stops against its tolerance on the simplex's extent).
class MotionEnergy : public cv::MinProblemSolver::Function {
 public:
  MotionEnergy(const RayCaster& caster, std::vector<LevelView> views, const Eigen::Vector3d& center, double size,
               double trans_unit, double scale, const AlignmentOptions& options, const EnergyRender& render)
      : caster_(caster),
        views_(std::move(views)),
        center_(center),
        trans_unit_(trans_unit),
        scale_(scale),
        sigma_deg_(options.sigma_deg),
        prior_weight_(options.depth_prior_weight),
        prior_sigma_(options.initial_trans_frac * size),
        render_(render) {}

  int getDims() const override { return 6; }
  double calc(const double* x) const override {
    ++evaluations_;
    const Rigid3d motion = Motion(x);
    double sum = 0;
    for (const LevelView& v : views_) {
      const Rigid3d pose = v.base * motion;
      const double dz = ((pose * center_).z() - v.z0) / prior_sigma_;
      EnergyRender render = render_;
      render.pixel_step = v.pixel_step;
      render.shown_face_normals = v.shown_face_normals;
      EnergyStats stats;
      sum += AlignmentEnergy(caster_, *v.map, *v.camera, pose, sigma_deg_, render, &stats) + prior_weight_ * dz * dz;
      rays_ += stats.rays;
    }
    return scale_ * sum / static_cast<double>(views_.size());
  }
  Rigid3d Motion(const double* x) const { return ObjectMotion(x, center_, trans_unit_); }
  int evaluations() const { return evaluations_; }
  int64_t rays() const { return rays_; }

 private:
  const RayCaster& caster_;
  std::vector<LevelView> views_;
  Eigen::Vector3d center_;
  double trans_unit_, scale_, sigma_deg_, prior_weight_, prior_sigma_;
  EnergyRender render_;
  mutable int evaluations_ = 0;
  mutable int64_t rays_ = 0;
};

// A view's image pyramid, finest first: the map low-passed to what the mesh can show (a Gaussian
// of map_blur_edges mean edge lengths seen at the distance of the object's centre), then halved
// down to coarsest_width.
struct Pyramid {
  std::vector<NormalMap> maps;
  std::vector<CameraIntrinsics> cameras;
};

StatusOr<Pyramid> MakePyramid(const AlignmentView& view, const Sphere& sphere, double mean_edge,
                              const AlignmentOptions& options, bool surface_weights) {
  M23_RETURN_IF_ERROR(view.intrinsics.Check());
  if (view.map == nullptr) return InvalidInput("alignment: no normal map");
  const NormalMap& map = *view.map;
  if (map.normals.cols != view.intrinsics.width || map.normals.rows != view.intrinsics.height) {
    return InvalidInput("alignment: the normal map is " + std::to_string(map.normals.cols) + "x" +
                        std::to_string(map.normals.rows) + " but the camera is " +
                        std::to_string(view.intrinsics.width) + "x" + std::to_string(view.intrinsics.height));
  }
  if (cv::countNonZero(map.mask) == 0) return InvalidInput("alignment: the normal map has no valid pixel");
  const double depth = (view.cam_from_world_init * sphere.center).z();
  const double sigma_px = depth > 0 ? options.map_blur_edges * mean_edge * view.intrinsics.fx / depth : 0.0;
  Pyramid pyramid;
  pyramid.maps = {BlurNormalMap(map, sigma_px, surface_weights ? &view.intrinsics : nullptr)};
  pyramid.cameras = {view.intrinsics};
  while (pyramid.maps.back().normals.cols / 2 >= options.coarsest_width) {
    pyramid.maps.push_back(DownsampleNormalMap(pyramid.maps.back()));
    pyramid.cameras.push_back(pyramid.cameras.back().Scaled(0.5));
  }
  return pyramid;
}

}  // namespace

StatusOr<RigidAlignment> AlignRigidly(const RayCaster& caster, const std::vector<AlignmentView>& views,
                                      const AlignmentOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
  if (views.empty()) return InvalidInput("alignment: no views");
  const auto start = std::chrono::steady_clock::now();
  auto log = GetLogger("reconstruct");
  const Sphere& sphere = caster.bounding_sphere();
  const double size = 2 * sphere.radius;
  const double mean_edge = caster.mean_edge_length();
  const EnergyRender render{options.mesh_normals == "face", options.bounded_render, 1, options.packet_rays,
                            options.lean_render};
  for (const AlignmentView& v : views) {
    if (v.shown_face_normals == nullptr) continue;
    if (!render.face_normals || !render.lean)
      return InvalidInput(
          "alignment: normals shown in place of the faces' own need mesh_normals = \"face\" and "
          "lean_render");
    if (v.shown_face_normals->size() != caster.mesh().faces.size())
      return InvalidInput("alignment: " + std::to_string(v.shown_face_normals->size()) + " normals shown for " +
                          std::to_string(caster.mesh().faces.size()) + " faces");
  }

  std::vector<Pyramid> pyramids;
  int levels = std::numeric_limits<int>::max();
  for (size_t v = 0; v < views.size(); ++v) {
    auto pyramid = MakePyramid(views[v], sphere, mean_edge, options, options.SurfaceWeightedBlur(views.size()));
    if (!pyramid.ok())
      return views.size() == 1 ? pyramid.status() : pyramid.status().WithContext("view " + std::to_string(v));
    levels = std::min(levels, static_cast<int>(pyramid->maps.size()));
    pyramids.push_back(std::move(*pyramid));
  }
  const int finest = std::min(options.finest_level, levels - 1);

  RigidAlignment result;
  result.views.resize(views.size());
  // Each view's energy at the finest level used; the joint energy is their mean.
  auto finest_energies = [&](const std::vector<Rigid3d>& poses, std::vector<AlignmentResult>* out, bool initial) {
    double sum = 0;
    for (size_t v = 0; v < views.size(); ++v) {
      EnergyStats stats;
      EnergyRender view_render = render;
      view_render.shown_face_normals = views[v].shown_face_normals;
      const double e = AlignmentEnergy(caster, pyramids[v].maps[finest], pyramids[v].cameras[finest], poses[v],
                                       options.sigma_deg, view_render, &stats);
      result.rays += stats.rays;
      (initial ? (*out)[v].initial_energy : (*out)[v].energy) = e;
      (*out)[v].overlap = stats.overlap;
      sum += e;
    }
    return sum / static_cast<double>(views.size());
  };
  std::vector<Rigid3d> init_poses;
  for (const AlignmentView& v : views) init_poses.push_back(v.cam_from_world_init);
  result.initial_energy = finest_energies(init_poses, &result.views, true);
  for (size_t v = 0; v < views.size(); ++v) {
    if (result.views[v].overlap < options.min_initial_overlap) {
      return InvalidInput("alignment: at the initial pose" +
                          (views.size() == 1 ? std::string() : " of view " + std::to_string(v)) + " the mesh covers " +
                          std::to_string(result.views[v].overlap * 100) + "% of the map's pixels (at least " +
                          std::to_string(options.min_initial_overlap * 100) + "% needed): give a better initial pose");
    }
  }

  // Nelder-Mead's coordinates: degrees, and translation in units of the error expected per degree.
  const double trans_unit_frac = options.initial_trans_frac / options.initial_rot_deg;
  // OpenCV stops a run when the simplex's extent or its energies' spread falls below one epsilon;
  // scaling the energy keeps the latter at 1e-7 whatever the tolerance on the former.
  constexpr double kEnergyTolerance = 1e-7;
  const double tolerance = options.pose_tolerance_deg > 0 ? options.pose_tolerance_deg : kEnergyTolerance;
  const double energy_scale = tolerance / kEnergyTolerance;
  Rigid3d motion;  // identity
  // Step sizes: the expected error at the coarsest level, shrinking by half per level.
  double rot_step = options.initial_rot_deg, trans_step = options.initial_trans_frac;
  for (int level = levels - 1; level >= finest; --level) {
    std::vector<LevelView> level_views;
    for (size_t v = 0; v < views.size(); ++v) {
      // The finer levels score a subsample of their pixels: neighbours of the low-passed map say
      // nearly the same, and rays are the cost.
      const int step = level == levels - 1 ? 1 : std::max(1, options.fine_pixel_step >> (level - finest));
      level_views.push_back({&pyramids[v].maps[level], &pyramids[v].cameras[level],
                             views[v].cam_from_world_init * motion, (init_poses[v] * sphere.center).z(), step,
                             views[v].shown_face_normals});
    }
    cv::Ptr<MotionEnergy> energy = cv::makePtr<MotionEnergy>(caster, std::move(level_views), sphere.center, size,
                                                             trans_unit_frac * size, energy_scale, options, render);
    cv::Ptr<cv::DownhillSolver> solver = cv::DownhillSolver::create();
    solver->setFunction(energy);
    solver->setTermCriteria(
        cv::TermCriteria(cv::TermCriteria::MAX_ITER + cv::TermCriteria::EPS, options.max_evaluations, tolerance));
    cv::Mat x = cv::Mat::zeros(1, 6, CV_64F);
    double value = energy->calc(x.ptr<double>());
    for (int run = 0; run <= options.restarts; ++run) {
      // Each restart: a simplex around the best point, half the size of the previous one.
      const double shrink = std::pow(0.5, run);
      const double t = trans_step / trans_unit_frac * shrink;
      const cv::Mat step = (cv::Mat_<double>(1, 6) << rot_step * shrink, rot_step * shrink, rot_step * shrink, t, t, t);
      solver->setInitStep(step);
      cv::Mat candidate = x.clone();
      const double v = solver->minimize(candidate);
      if (v < value) {
        value = v;
        x = candidate;
      }
    }
    motion = motion * energy->Motion(x.ptr<double>());
    result.evaluations += energy->evaluations();
    result.rays += energy->rays();
    log->debug("align level {} ({} views, {}x{}): energy {:.5f}, {} evaluations", level, views.size(),
               pyramids[0].cameras[level].width, pyramids[0].cameras[level].height, value / energy_scale,
               energy->evaluations());
    rot_step = std::max(0.5 * rot_step, 0.02);
    trans_step = std::max(0.5 * trans_step, 2e-4);
  }

  std::vector<Rigid3d> poses;
  for (const AlignmentView& v : views) poses.push_back(v.cam_from_world_init * motion);
  result.energy = finest_energies(poses, &result.views, false);
  // Accept only an improvement: otherwise every view keeps its start, and says why.
  bool covered = true;
  for (const AlignmentResult& r : result.views) covered = covered && r.overlap >= options.min_initial_overlap;
  if (!(result.energy < result.initial_energy) || !covered) {
    result.reason = !covered ? "the aligned mesh covers too little of a map: kept the initial pose"
                             : fmt::format("the energy did not go down ({:.5f} -> {:.5f}): kept the initial pose",
                                           result.initial_energy, result.energy);
    motion = Rigid3d();
    poses = init_poses;
    result.energy = finest_energies(poses, &result.views, false);
  }
  result.usable = result.reason.empty();
  result.object_motion = motion;
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  for (size_t v = 0; v < views.size(); ++v) {
    AlignmentResult& r = result.views[v];
    r.cam_from_world = poses[v];
    r.evaluations = result.evaluations;
    r.rays = result.rays;
    r.seconds = result.seconds;
    r.usable = result.usable;
    r.reason = result.reason;
  }
  return result;
}

StatusOr<AlignmentResult> AlignView(const RayCaster& caster, const NormalMap& map, const CameraIntrinsics& intrinsics,
                                    const Rigid3d& cam_from_world_init, const AlignmentOptions& options,
                                    const std::vector<Eigen::Vector3f>* shown_face_normals) {
  M23_ASSIGN_OR_RETURN(RigidAlignment joint,
                       AlignRigidly(caster, {{&map, intrinsics, cam_from_world_init, shown_face_normals}}, options));
  return joint.views[0];
}

}  // namespace m23
