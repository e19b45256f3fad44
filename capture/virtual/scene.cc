#include "capture/virtual/scene.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <set>

#include "core/check.h"
#include "core/file_util.h"
#include "core/image_io.h"
#include "core/json.h"
#include "core/mesh_io.h"
#include "core/raycaster.h"
#include "reconstruct/synthetic.h"

namespace m23::virtual_rig {

namespace fs = std::filesystem;
using Eigen::Vector3d;

namespace {

constexpr double kPi = std::numbers::pi;

bool Finite(const Vector3d& v) {
  return v.allFinite();
}

// Nearest intersection t > t_min of the ray o + t d with a sphere; infinity when none.
double IntersectSphere(const Vector3d& o, const Vector3d& d, const Vector3d& center, double radius,
                       double t_min = 1e-9) {
  const Vector3d oc = o - center;
  const double a = d.squaredNorm();
  const double b = oc.dot(d);
  const double c = oc.squaredNorm() - radius * radius;
  const double disc = b * b - a * c;
  if (disc < 0) return std::numeric_limits<double>::infinity();
  const double sq = std::sqrt(disc);
  double t = (-b - sq) / a;
  if (t > t_min) return t;
  t = (-b + sq) / a;
  if (t > t_min) return t;
  return std::numeric_limits<double>::infinity();
}

// What a primary ray hit.
enum class Surface : uint8_t { kNone, kObject, kBackdrop, kSphere };

struct Hit {
  Surface surface = Surface::kNone;
  int sphere = -1;
  Vector3d point = Vector3d::Zero();
  Vector3d normal = Vector3d::Zero();
};

}  // namespace

Status SphereTarget::Check(const std::string& field) const {
  if (kind != "mirror" && kind != "matte")
    return InvalidInput(field + ".kind: expected \"mirror\" or \"matte\", got \"" + kind + "\"");
  if (!Finite(center_in_cam) || center_in_cam.z() <= 0) {
    return InvalidInput(field + ".center_m: expected a finite point in front of the camera (z > 0)");
  }
  if (!(radius_m > 0) || !std::isfinite(radius_m)) return InvalidInput(field + ".radius_m: expected > 0");
  if (!(reflectance > 0 && reflectance <= 1)) return InvalidInput(field + ".reflectance: expected in (0, 1]");
  return Status::Ok();
}

std::vector<SphereTarget> VirtualSceneOptions::DefaultSpheres() {
  SphereTarget mirror;
  mirror.kind = "mirror";
  mirror.center_in_cam = Vector3d(-0.1, 0.06, 0.55);  // low and in front: no LED's shadow of the object reaches it
  mirror.radius_m = 0.0125;
  mirror.reflectance = 0.9;
  SphereTarget matte = mirror;
  matte.kind = "matte";
  matte.center_in_cam = Vector3d(0.1, 0.06, 0.55);
  matte.reflectance = 0.85;
  return {mirror, matte};
}

std::vector<LedRing> VirtualSceneOptions::DefaultRings() {
  LedRing inner;  // ~27 degrees off the optical axis at the object
  inner.count = 12;
  inner.first_channel = 0;
  inner.radius_m = 0.25;
  inner.z_m = 0.1;
  inner.phase_deg = 0;
  LedRing outer = inner;  // ~56 degrees
  outer.first_channel = 12;
  outer.radius_m = 0.45;
  outer.z_m = 0.3;
  outer.phase_deg = 15;
  return {inner, outer};
}

Status VirtualSceneOptions::Check() const {
  M23_RETURN_IF_ERROR(CheckOptionFields(*this).InTable("virtual"));
  if (object.empty()) return InvalidInput("virtual.object: expected a scene name or a mesh path");
  if (!IsProceduralScene(object)) {
    // Checked here, so that `rig doctor` says it, not the renderer mid-capture.
    if (const Status exists = CheckExists(ResolveSceneName(object)); !exists.ok()) {
      return InvalidInput(std::string("virtual.object: not one of ") + kProceduralScenes + ", and " + exists.message());
    }
  }
  if (!(object_distance_m > object_radius_m)) {
    return InvalidInput("virtual.object_distance_m: expected more than object_radius_m (the camera would be inside)");
  }
  if (!(backdrop_z_m > object_distance_m + object_radius_m)) {
    return InvalidInput("virtual.backdrop_z_m: expected behind the object (> object_distance_m + object_radius_m)");
  }
  for (size_t i = 0; i < spheres.size(); ++i) {
    M23_RETURN_IF_ERROR(spheres[i].Check("virtual.spheres[" + std::to_string(i) + "]"));
  }
  if (rings.empty() && flash_channel < 0) {
    return InvalidInput("virtual.rings: expected at least one ring of LEDs (or a hand-held flash, flash_channel)");
  }
  if (flash_inner_deg > flash_cone_deg) return InvalidInput("virtual.flash_inner_deg: expected <= flash_cone_deg");
  if (flash_max_distance_m < flash_min_distance_m) {
    return InvalidInput("virtual.flash_max_distance_m: expected >= flash_min_distance_m");
  }
  std::set<int> channels;
  if (flash_channel >= 0) channels.insert(flash_channel);
  int led_count = 0;
  for (size_t i = 0; i < rings.size(); ++i) {
    const std::string field = "virtual.rings[" + std::to_string(i) + "]";
    M23_RETURN_IF_ERROR(rings[i].Check(field));
    for (int k = 0; k < rings[i].count; ++k) {
      if (!channels.insert(rings[i].first_channel + k).second) {
        return InvalidInput(field + ".first_channel: channel " + std::to_string(rings[i].first_channel + k) +
                            " is already used by another ring or the hand-held flash");
      }
    }
    led_count += rings[i].count;
  }
  if (!led_intensities.empty() && static_cast<int>(led_intensities.size()) != led_count) {
    return InvalidInput("virtual.led_intensities: expected one value per LED (" + std::to_string(led_count) +
                        "), got " + std::to_string(led_intensities.size()));
  }
  for (size_t i = 0; i < led_intensities.size(); ++i) {
    if (!(led_intensities[i] > 0) || !std::isfinite(led_intensities[i])) {
      return InvalidInput("virtual.led_intensities[" + std::to_string(i) + "]: expected > 0");
    }
  }
  if (white_level <= black_level) return InvalidInput("virtual.white_level: expected more than black_level");
  return Status::Ok();
}

namespace {

Status ReadPoint(ConfigSection& section, const std::string& key, Vector3d* out) {
  if (!section.Has(key)) return Status::Ok();
  std::vector<double> values;
  section.Read(key, &values);
  if (values.size() != 3) {
    section.Fail(key, "expected [x, y, z] in metres");
    return Status::Ok();
  }
  *out = Vector3d(values[0], values[1], values[2]);
  return Status::Ok();
}

}  // namespace

CameraIntrinsics VirtualSceneOptions::Intrinsics() const {
  CameraIntrinsics k;
  k.width = width_px;
  k.height = height_px;
  k.fx = k.fy = focal_px;
  k.cx = (width_px - 1) / 2.0;
  k.cy = (height_px - 1) / 2.0;
  return k;
}

Status ReadVirtualSceneOptions(ConfigSection section, VirtualSceneOptions* options) {
  VirtualSceneOptions& o = *options;
  ReadOptionFields(section, &o);
  int seed = static_cast<int>(o.seed);
  section.Read("seed", &seed);
  if (seed < 0) section.Fail("seed", "expected a seed >= 0, got " + std::to_string(seed));
  o.seed = static_cast<uint64_t>(std::max(seed, 0));
  if (section.Has("spheres")) {
    o.spheres.clear();
    for (ConfigSection s : section.Sections("spheres")) {
      SphereTarget target;
      s.Read("kind", &target.kind);
      M23_RETURN_IF_ERROR(ReadPoint(s, "center_m", &target.center_in_cam));
      s.Read("radius_m", &target.radius_m);
      s.Read("reflectance", &target.reflectance);
      o.spheres.push_back(target);
    }
  }
  if (section.Has("rings")) {
    o.rings.clear();
    for (ConfigSection s : section.Sections("rings")) {
      LedRing ring;
      ring.ReadConfig(s);
      o.rings.push_back(ring);
    }
  }
  return Status::Ok();
}

struct VirtualScene::Impl {
  std::unique_ptr<RayCaster> caster;  // the object, in its own frame
};

VirtualScene::~VirtualScene() = default;

StatusOr<std::unique_ptr<VirtualScene>> VirtualScene::Create(const VirtualSceneOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
  std::unique_ptr<VirtualScene> scene(new VirtualScene);
  scene->options_ = options;
  scene->impl_ = std::make_unique<Impl>();

  SimulateOptions simulate;
  simulate.scene = ResolveSceneName(options.object);
  simulate.level = options.object_level;
  M23_ASSIGN_OR_RETURN(Mesh mesh, MakeSceneMesh(simulate));
  // Scale and centre: the bounding sphere becomes the origin with radius object_radius_m.
  const Sphere bounds = BoundingSphere(mesh.vertices);
  if (!(bounds.radius > 0)) return InvalidInput("virtual.object: " + options.object + " has no extent");
  for (Vector3d& v : mesh.vertices) v = (v - bounds.center) * (options.object_radius_m / bounds.radius);
  mesh.normals.clear();
  ComputeVertexNormals(&mesh);
  scene->object_ = mesh;
  M23_ASSIGN_OR_RETURN(scene->impl_->caster, RayCaster::Create(scene->object_));

  scene->intrinsics_ = options.Intrinsics();

  int index = 0;
  for (const LedRing& ring : options.rings) {
    for (int k = 0; k < ring.count; ++k, ++index) {
      VirtualLed led;
      led.channel = ring.first_channel + k;
      led.position_in_cam = ring.Position(k);
      led.intensity = options.led_intensities.empty() ? 1.0 : options.led_intensities[index];
      scene->leds_.push_back(led);
    }
  }
  if (options.flash_channel >= 0) {  // the hand-held flash, at its nominal place: on the camera axis
    VirtualLed flash;
    flash.channel = options.flash_channel;
    flash.position_in_cam = Vector3d(0, 0, options.object_distance_m) -
                            0.5 * (options.flash_min_distance_m + options.flash_max_distance_m) * Vector3d::UnitZ();
    flash.intensity = options.flash_intensity;
    scene->leds_.push_back(flash);
  }
  std::sort(scene->leds_.begin(), scene->leds_.end(),
            [](const VirtualLed& a, const VirtualLed& b) { return a.channel < b.channel; });
  return scene;
}

int64_t TurntableSteps(const VirtualSceneOptions& options, int view) {
  M23_CHECK(view >= 0 && view < options.views);
  return std::llround(static_cast<double>(view) * options.turntable_steps_per_rev / options.views);
}

Rigid3d TurntablePose(const VirtualSceneOptions& options, int view) {
  return TurntablePoseAtSteps(options, TurntableSteps(options, view));
}

Rigid3d TurntablePoseAtSteps(const VirtualSceneOptions& options, int64_t steps) {
  // The object's files are y up, z toward the viewer; the camera is y down, z forward: a half
  // turn about x puts the object upright, facing the camera. The turntable then turns it about
  // its own vertical axis.
  const Eigen::Quaterniond upright(Eigen::AngleAxisd(kPi, Vector3d::UnitX()));
  const double angle = 2 * kPi * static_cast<double>(steps) / options.turntable_steps_per_rev;
  const Eigen::Quaterniond turn(Eigen::AngleAxisd(angle, Vector3d::UnitY()));
  return Rigid3d(upright * turn, Vector3d(0, 0, options.object_distance_m));
}

Rigid3d VirtualScene::ObjectPose(int view) const {
  return TurntablePose(options_, view);
}

const VirtualLed* VirtualScene::Led(int channel) const {
  for (const VirtualLed& led : leds_) {
    if (led.channel == channel) return &led;
  }
  return nullptr;
}

SphereImage VirtualScene::SphereInImage(int index) const {
  M23_CHECK(index >= 0 && index < static_cast<int>(options_.spheres.size()));
  const SphereTarget& s = options_.spheres[index];
  SphereImage image;
  image.center_px = intrinsics_.Project(s.center_in_cam);
  // The half-angle of the cone tangent to the sphere, at the focal length: the outline's radius for
  // a sphere on the optical axis (off axis the outline is an ellipse about a shifted centre).
  image.radius_px = options_.focal_px * std::tan(std::asin(s.radius_m / s.center_in_cam.norm()));
  return image;
}

Vector3d VirtualScene::LightDirection(int channel, const Vector3d& point_in_cam) const {
  const VirtualLed* led = Led(channel);
  M23_CHECK(led != nullptr);
  return (led->position_in_cam - point_in_cam).normalized();
}

double VirtualScene::Irradiance(int channel, const Vector3d& point_in_cam) const {
  const VirtualLed* led = Led(channel);
  M23_CHECK(led != nullptr);
  return led->intensity / (led->position_in_cam - point_in_cam).squaredNorm();
}

cv::Mat VirtualScene::RenderRadiance(int view, uint64_t lit_mask) const {
  M23_CHECK(view >= 0 && view < options_.views);
  return RenderRadianceAt(ObjectPose(view), lit_mask);
}

Vector3d VirtualScene::HandheldFlashPosition(uint64_t shot) const {
  std::mt19937_64 rng(options_.seed * 1000003ull + shot);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  // Uniform on the cap of the cone about the object-to-camera axis (-z), at a uniform distance.
  const double cos_max = std::cos(options_.flash_cone_deg * kPi / 180);
  const double cos_min = std::cos(options_.flash_inner_deg * kPi / 180);
  const double cos_t = cos_min - u(rng) * (cos_min - cos_max), sin_t = std::sqrt(std::max(0.0, 1 - cos_t * cos_t));
  const double phi = 2 * kPi * u(rng);
  const double d =
      options_.flash_min_distance_m + u(rng) * (options_.flash_max_distance_m - options_.flash_min_distance_m);
  const Vector3d direction(sin_t * std::cos(phi), sin_t * std::sin(phi), -cos_t);
  return Vector3d(0, 0, options_.object_distance_m) + d * direction;
}

cv::Mat VirtualScene::RenderRadianceAt(const Rigid3d& cam_from_object, uint64_t lit_mask,
                                       const std::optional<Vector3d>& flash_position) const {
  const int width = options_.width_px, height = options_.height_px, n = options_.samples_per_pixel;
  const Rigid3d object_from_cam = cam_from_object.Inverse();
  const Eigen::Matrix3d object_to_cam = cam_from_object.RotationMatrix();
  std::vector<const VirtualLed*> lit;
  VirtualLed held;  // the hand-held flash where the operator holds it
  for (const VirtualLed& led : leds_) {
    if (led.channel >= 64 || !((lit_mask >> led.channel) & 1u)) continue;
    if (led.channel == options_.flash_channel && flash_position) {
      held = led;
      held.position_in_cam = *flash_position;
      lit.push_back(&held);
    } else {
      lit.push_back(&led);
    }
  }
  const auto& spheres = options_.spheres;
  const double kd_object = options_.object_albedo / kPi;
  const double ks_object = options_.object_specular * (options_.object_shininess + 8) / (8 * kPi);
  const double ambient = options_.ambient;
  cv::Mat out(height, width, CV_32FC3, cv::Scalar::all(0));

  // First hit of the segment p -> p + d (t in (0, 1)) against the spheres other than `skip`.
  auto spheres_block = [&](const Vector3d& p, const Vector3d& d, int skip) {
    for (size_t s = 0; s < spheres.size(); ++s) {
      if (static_cast<int>(s) == skip) continue;
      if (IntersectSphere(p, d, spheres[s].center_in_cam, spheres[s].radius_m) < 1.0) return true;
    }
    return false;
  };

  // Mirror hits show only the ambient; their highlights are added in closed form after the bands.
  auto is_mirror = [&](const Hit& hit) {
    return hit.surface == Surface::kSphere && spheres[hit.sphere].kind == "mirror";
  };

  // Rows in bands, so that the rays of a band fit in memory at any size. The band's buffers are
  // made once and reused (a fresh allocation per band costs its page faults again each time), and
  // every per-ray loop runs in parallel.
  const int band = std::max(1, 262144 / (width * n * n));
  const int band_rays = std::min(height, band) * width * n * n;
  const Eigen::Matrix3d cam_to_object = object_from_cam.RotationMatrix();
  std::vector<Vector3d> dirs(band_rays), dirs_obj(band_rays);
  std::vector<Vector3d> origins_obj(band_rays, object_from_cam.translation);
  std::vector<Hit> hits(band_rays);
  std::vector<Vector3d> shadow_origins(band_rays * lit.size()), shadow_dirs(band_rays * lit.size());
  std::vector<Vector3d> colour(band_rays);
  std::vector<int> faces;
  std::vector<Eigen::Vector2f> bary;
  for (int y0 = 0; y0 < height; y0 += band) {
    const int y1 = std::min(height, y0 + band);
    const int count = (y1 - y0) * width * n * n;
    if (count < band_rays) {  // the last, shorter band
      dirs.resize(count);
      dirs_obj.resize(count);
      origins_obj.resize(count);
      shadow_origins.resize(count * lit.size());
      shadow_dirs.resize(count * lit.size());
    }
    cv::parallel_for_(cv::Range(0, count), [&](const cv::Range& range) {
      for (int i = range.start; i < range.end; ++i) {
        const int s = i % (n * n), pixel_index = i / (n * n);
        const int x = pixel_index % width, y = y0 + pixel_index / width;
        const Eigen::Vector2d pixel(x + (s % n + 0.5) / n - 0.5, y + (s / n + 0.5) / n - 0.5);
        dirs[i] = intrinsics_.Unproject(pixel);
        // Primary rays against the object, in its frame.
        dirs_obj[i] = cam_to_object * dirs[i];
      }
    });
    const std::vector<float> t_object = impl_->caster->CastRays(origins_obj, dirs_obj, &faces, &bary);

    cv::parallel_for_(cv::Range(0, count), [&](const cv::Range& range) {
      for (int i = range.start; i < range.end; ++i) {
        const Vector3d& d = dirs[i];
        double best = std::isfinite(t_object[i]) ? t_object[i] : std::numeric_limits<double>::infinity();
        Hit hit;
        if (std::isfinite(best)) {
          hit.surface = Surface::kObject;
          const Vector3d n_obj = SurfaceNormalAt(object_, faces[i], bary[i].cast<double>());
          hit.normal = (object_to_cam * n_obj).normalized();
        }
        for (size_t s = 0; s < spheres.size(); ++s) {
          const double t = IntersectSphere(Vector3d::Zero(), d, spheres[s].center_in_cam, spheres[s].radius_m);
          if (t < best) {
            best = t;
            hit.surface = Surface::kSphere;
            hit.sphere = static_cast<int>(s);
            hit.normal = (best * d - spheres[s].center_in_cam).normalized();
          }
        }
        if (d.z() > 0) {
          const double t = options_.backdrop_z_m / d.z();
          if (t < best) {
            best = t;
            hit.surface = Surface::kBackdrop;
            hit.normal = Vector3d(0, 0, -1);
          }
        }
        if (hit.surface != Surface::kNone) hit.point = best * d;
        hits[i] = hit;
      }
    });

    // Shadow rays toward each lit LED, against the object (batched through Embree) and the
    // spheres (analytic); none for misses and mirrors.
    cv::parallel_for_(cv::Range(0, count), [&](const cv::Range& range) {
      for (int i = range.start; i < range.end; ++i) {
        for (size_t l = 0; l < lit.size(); ++l) {
          const size_t k = l * count + i;
          const Vector3d p = hits[i].point + 1e-6 * hits[i].normal;
          const Vector3d segment = hits[i].surface == Surface::kNone || is_mirror(hits[i])
                                       ? Vector3d::Zero()
                                       : Vector3d(lit[l]->position_in_cam - p);
          if (segment.squaredNorm() == 0) {  // nothing to test: a ray far away, pointing away
            shadow_origins[k] = object_from_cam * Vector3d(0, 0, -1e3);
            shadow_dirs[k] = cam_to_object * Vector3d(0, 0, -1);
            continue;
          }
          shadow_origins[k] = object_from_cam * p;
          shadow_dirs[k] = cam_to_object * segment;
        }
      }
    });
    const std::vector<float> t_shadow =
        lit.empty() ? std::vector<float>() : impl_->caster->CastRays(shadow_origins, shadow_dirs);

    cv::parallel_for_(cv::Range(0, count), [&](const cv::Range& range) {
      for (int i = range.start; i < range.end; ++i) {
        const Hit& hit = hits[i];
        colour[i] = Vector3d::Zero();
        if (hit.surface == Surface::kNone) continue;
        Vector3d rgb = Vector3d::Zero();
        const Vector3d view_dir = -hit.point.normalized();
        const double albedo = hit.surface == Surface::kObject     ? options_.object_albedo
                              : hit.surface == Surface::kBackdrop ? options_.backdrop_albedo
                                                                  : spheres[hit.sphere].reflectance;
        rgb += Vector3d::Constant(ambient * albedo);
        if (is_mirror(hit)) {  // highlights come in closed form after the bands
          colour[i] = rgb;
          continue;
        }
        const Vector3d p = hit.point + 1e-6 * hit.normal;
        for (size_t l = 0; l < lit.size(); ++l) {
          const VirtualLed& led = *lit[l];
          const Vector3d to_led = led.position_in_cam - p;
          const double dist2 = to_led.squaredNorm();
          const Vector3d l_dir = to_led / std::sqrt(dist2);
          const double cosine = hit.normal.dot(l_dir);
          if (cosine <= 0) continue;
          if (t_shadow[l * count + i] < 1.0f) continue;
          if (spheres_block(p, to_led, hit.surface == Surface::kSphere ? hit.sphere : -1)) continue;
          const double irradiance = led.intensity * cosine / dist2;
          double brdf = albedo / kPi;
          if (hit.surface == Surface::kObject) {
            brdf = kd_object;
            const Vector3d half = (l_dir + view_dir).normalized();
            brdf += ks_object * std::pow(std::max(0.0, hit.normal.dot(half)), options_.object_shininess);
          }
          rgb += brdf * irradiance * led.color_rgb;
        }
        colour[i] = rgb;
      }
    });
    for (int y = y0; y < y1; ++y) {
      auto* row = out.ptr<cv::Vec3f>(y);
      for (int x = 0; x < width; ++x) {
        Vector3d sum = Vector3d::Zero();
        for (int s = 0; s < n * n; ++s) sum += colour[((y - y0) * width + x) * n * n + s];
        sum /= n * n;
        row[x] = cv::Vec3f(static_cast<float>(sum.z()), static_cast<float>(sum.y()), static_cast<float>(sum.x()));
      }
    }
  }
  for (size_t s = 0; s < spheres.size(); ++s) {
    if (spheres[s].kind != "mirror") continue;
    for (const VirtualLed* led : lit) AddMirrorHighlight(static_cast<int>(s), *led, cam_from_object, &out);
  }
  return out;
}

// A perfect mirror shows an LED as a tiny virtual image, far smaller than a pixel for a ring LED
// and a calibration ball: rays would miss it. So it is added in closed form. The reflection point
// p on the sphere is where the normal bisects the directions to the camera and to the LED; the
// pixel area A that sees the LED follows from the solid angle of the LED's disc at p and the
// mirror's magnification |dr/du x dr/dv| (solid angle of reflected rays per square pixel):
//   sum of radiance over the highlight = rho * L_led * A = rho * I / (|LED - p|^2 * |dr/du x dr/dv|),
// independent of the LED's radius. It is splatted at the exact sub-pixel projection of p with a
// Gaussian footprint integrated over each pixel (the optical blur of Expose() comes on top).
void VirtualScene::AddMirrorHighlight(int sphere, const VirtualLed& led, const Rigid3d& cam_from_object,
                                      cv::Mat* radiance) const {
  const SphereTarget& mirror = options_.spheres[sphere];
  const Vector3d& c = mirror.center_in_cam;
  const double radius = mirror.radius_m;
  Vector3d n = (led.position_in_cam - c).normalized() + (-c).normalized();
  n.normalize();
  for (int it = 0; it < 200; ++it) {
    const Vector3d p = c + radius * n;
    const Vector3d next = ((-p).normalized() + (led.position_in_cam - p).normalized()).normalized();
    const double change = (next - n).norm();
    n = next;
    if (change < 1e-15) break;
  }
  const Vector3d p = c + radius * n;
  if (n.dot(-p) <= 0 || n.dot(led.position_in_cam - p) <= 0) return;  // not visible, or lit from behind
  // Occluders: the object on the way from the camera or to the LED, the other spheres.
  const Rigid3d object_from_cam = cam_from_object.Inverse();
  const Vector3d q = p + 1e-6 * n;
  const std::vector<Vector3d> origins = {object_from_cam * Vector3d::Zero(), object_from_cam * q};
  const std::vector<Vector3d> dirs = {object_from_cam.RotationMatrix() * (p * (1 - 1e-6)),
                                      object_from_cam.RotationMatrix() * (led.position_in_cam - q)};
  const std::vector<float> t = impl_->caster->CastRays(origins, dirs);
  if (t[0] < 1.0f || t[1] < 1.0f) return;
  for (size_t s = 0; s < options_.spheres.size(); ++s) {
    if (static_cast<int>(s) == sphere) continue;
    const SphereTarget& other = options_.spheres[s];
    if (IntersectSphere(Vector3d::Zero(), p, other.center_in_cam, other.radius_m) < 1.0 ||
        IntersectSphere(q, led.position_in_cam - q, other.center_in_cam, other.radius_m) < 1.0) {
      return;
    }
  }
  const Eigen::Vector2d u = intrinsics_.Project(p);
  // Reflected direction of the ray through pixel (x, y), by the analytic sphere intersection.
  auto reflected = [&](const Eigen::Vector2d& pixel) -> Vector3d {
    const Vector3d d = intrinsics_.Unproject(pixel).normalized();
    const double t_hit = IntersectSphere(Vector3d::Zero(), d, c, radius);
    const Vector3d m = (t_hit * d - c).normalized();
    return d - 2 * d.dot(m) * m;
  };
  const double h = 1e-3;
  const Vector3d r0 = reflected(u);
  const Vector3d du = (reflected(u + Eigen::Vector2d(h, 0)) - r0) / h;
  const Vector3d dv = (reflected(u + Eigen::Vector2d(0, h)) - r0) / h;
  const double sr_per_px2 = du.cross(dv).norm();
  if (!(sr_per_px2 > 0) || !std::isfinite(sr_per_px2)) return;
  const double d2 = (led.position_in_cam - p).squaredNorm();
  const double energy = mirror.reflectance * led.intensity / (d2 * sr_per_px2);
  // Footprint: the virtual image's own radius, and at least 0.7 pixel (the lens's spot): a
  // pixel-integrated Gaussian narrower than that has a centroid biased toward pixel centres
  // (by up to exp(-2 pi^2 sigma^2) pixels: 0.1 at 0.33, 6e-5 at 0.7).
  const double area_px = kPi * led.radius_m * led.radius_m / d2 / sr_per_px2;
  const double sigma = std::max(std::sqrt(area_px / kPi), 0.7);
  const int reach = static_cast<int>(std::ceil(4 * sigma)) + 1;
  const int x0 = static_cast<int>(std::round(u.x())), y0 = static_cast<int>(std::round(u.y()));
  auto cell = [&](int k, double centre) {  // Gaussian mass over the pixel [k - 0.5, k + 0.5]
    const double s = sigma * std::sqrt(2.0);
    return 0.5 * (std::erf((k + 0.5 - centre) / s) - std::erf((k - 0.5 - centre) / s));
  };
  double total = 0;
  std::vector<double> wx(2 * reach + 1), wy(2 * reach + 1);
  for (int k = -reach; k <= reach; ++k) {
    wx[k + reach] = cell(x0 + k, u.x());
    wy[k + reach] = cell(y0 + k, u.y());
  }
  for (double a : wx)
    for (double b : wy) total += a * b;
  for (int j = -reach; j <= reach; ++j) {
    const int y = y0 + j;
    if (y < 0 || y >= radiance->rows) continue;
    auto* row = radiance->ptr<cv::Vec3f>(y);
    for (int i = -reach; i <= reach; ++i) {
      const int x = x0 + i;
      if (x < 0 || x >= radiance->cols) continue;
      const double e = energy * wx[i + reach] * wy[j + reach] / total;
      row[x] += cv::Vec3f(static_cast<float>(e * led.color_rgb.z()), static_cast<float>(e * led.color_rgb.y()),
                          static_cast<float>(e * led.color_rgb.x()));
    }
  }
}

cv::Mat VirtualScene::Expose(const cv::Mat& radiance, double exposure_s, uint64_t shot) const {
  M23_CHECK(radiance.type() == CV_32FC3);
  cv::Mat blurred;
  if (options_.blur_sigma_px > 0) {
    cv::GaussianBlur(radiance, blurred, cv::Size(0, 0), options_.blur_sigma_px, options_.blur_sigma_px,
                     cv::BORDER_REFLECT);
  } else {
    blurred = radiance;
  }
  const double scale = options_.gain_counts * exposure_s;
  const double epc = options_.electrons_per_count;
  cv::Mat out(radiance.size(), CV_16UC3);
  // One generator per row, seeded from (seed, shot, row): reproducible and parallel.
  cv::parallel_for_(cv::Range(0, radiance.rows), [&](const cv::Range& rows) {
    for (int y = rows.start; y < rows.end; ++y) {
      std::mt19937_64 rng(options_.seed * 0x9E3779B97F4A7C15ull + shot * 0xBF58476D1CE4E5B9ull + y);
      std::normal_distribution<double> gauss(0.0, 1.0);
      const auto* in = blurred.ptr<cv::Vec3f>(y);
      auto* o = out.ptr<cv::Vec3w>(y);
      for (int x = 0; x < radiance.cols; ++x) {
        for (int c = 0; c < 3; ++c) {
          const double signal = std::max(0.0, static_cast<double>(in[x][c]) * scale);
          // Shot noise: Poisson in electrons, approximated by a Gaussian of variance signal*epc.
          const double noisy = signal + gauss(rng) * std::sqrt(signal / epc) + gauss(rng) * options_.read_noise_counts;
          const double v = std::round(noisy + options_.black_level);
          o[x][c] = static_cast<uint16_t>(std::clamp(v, 0.0, static_cast<double>(options_.white_level)));
        }
      }
    }
  });
  return out;
}

void VirtualScene::RenderObjectNormals(int view, cv::Mat* normals, cv::Mat* mask) const {
  const RenderedView rendered = impl_->caster->Render(intrinsics_, ObjectPose(view));
  *normals = rendered.normals.clone();
  *mask = rendered.mask.clone();
  normals->setTo(cv::Scalar::all(0), ~rendered.mask);
}

Json VirtualScene::LightTruth(int channel, const Vector3d& position, double intensity, const Vector3d& color) const {
  Json at_spheres = Json::array();
  for (const SphereTarget& t : options_.spheres) {
    const Vector3d d = (position - t.center_in_cam).normalized();
    at_spheres.push_back({{"kind", t.kind},
                          {"direction", {d.x(), d.y(), d.z()}},
                          {"irradiance", intensity / (position - t.center_in_cam).squaredNorm()}});
  }
  const Vector3d d_object = (position - Vector3d(0, 0, options_.object_distance_m)).normalized();
  return {{"channel", channel},
          {"position_m", {position.x(), position.y(), position.z()}},
          {"intensity", intensity},
          {"color_rgb", {color.x(), color.y(), color.z()}},
          {"direction_at_object", {d_object.x(), d_object.y(), d_object.z()}},
          {"at_spheres", at_spheres}};
}

Status VirtualScene::WriteTruth(const fs::path& dir) const {
  // Written aside and moved into place whole: a truth/ left by an earlier run (or a link out of
  // the session in its place) is replaced, never written through.
  M23_RETURN_IF_ERROR(CheckConfinedTo(dir, dir / "truth"));
  M23_ASSIGN_OR_RETURN(StagedOutputDir staged,
                       StagedOutputDir::Make(dir / "truth", StagedOutputDir::Mode::kReplaceFolder));
  const fs::path truth = staged.path();
  M23_RETURN_IF_ERROR(WriteMeshPly(truth / "object.ply", object_));
  Json views = Json::array();
  for (int v = 0; v < options_.views; ++v) {
    const fs::path view_dir = truth / "views" / ViewDirName(v);
    M23_RETURN_IF_ERROR(EnsureDirectory(view_dir));
    NormalMap map;
    RenderObjectNormals(v, &map.normals, &map.mask);
    M23_RETURN_IF_ERROR(WriteNormalMap(view_dir / "normals.exr", map));
    M23_RETURN_IF_ERROR(WriteMask(view_dir / "mask.png", map.mask));
    const Json camera = {{"intrinsics", CameraIntrinsicsToJson(intrinsics_)},
                         {"cam_from_world_true", Rigid3dToJson(ObjectPose(v))},
                         {"cam_from_world_init", Rigid3dToJson(ObjectPose(v))}};
    M23_RETURN_IF_ERROR(WriteJsonFile(view_dir / "camera.json", camera));
    views.push_back({{"index", v}, {"cam_from_object", Rigid3dToJson(ObjectPose(v))}});
  }
  Json spheres = Json::array();
  for (size_t s = 0; s < options_.spheres.size(); ++s) {
    const SphereTarget& t = options_.spheres[s];
    const SphereImage image = SphereInImage(static_cast<int>(s));
    spheres.push_back({{"kind", t.kind},
                       {"center_m", {t.center_in_cam.x(), t.center_in_cam.y(), t.center_in_cam.z()}},
                       {"radius_m", t.radius_m},
                       {"reflectance", t.reflectance},
                       {"center_px", {image.center_px.x(), image.center_px.y()}},
                       {"radius_px", image.radius_px}});
  }
  Json lights = Json::array();
  for (const VirtualLed& led : leds_) {
    lights.push_back(LightTruth(led.channel, led.position_in_cam, led.intensity, led.color_rgb));
  }
  const Json scene = {{"schema", "merge23d.virtual-scene/1"},
                      {"frame", "camera (OpenCV: x right, y down, z forward), metres"},
                      {"object", options_.object},
                      {"object_radius_m", options_.object_radius_m},
                      {"intrinsics", CameraIntrinsicsToJson(intrinsics_)},
                      {"views", views},
                      {"spheres", spheres},
                      {"lights", lights}};
  M23_RETURN_IF_ERROR(WriteJsonFile(truth / "scene.json", scene));
  return staged.Commit();
}

}  // namespace m23::virtual_rig
