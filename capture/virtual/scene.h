// The virtual rig's scene: an object on a turntable, a mirror and a matte sphere beside it, a
// dark backdrop behind them (black velvet), a fixed camera and an LED ring around it, rendered per exposure under the
// LED that is lit (docs/virtual-rig.md).
//
// Frames. Everything is in the fixed camera's frame (OpenCV: x right, y down, z forward), metres.
// The camera, the LEDs and the spheres never move; the turntable turns the object about its axis
// (through the object centre, along -y) by whole motor steps: view v stands at the step nearest
// v * 360 / views degrees (TurntableSteps), where the rig's controller moves it, and a shot shows
// the table where the step pulses counted on the simulated pins put it. ObjectPose(v) is
// cam_from_object: the pose the Merge2-3D alignment must recover for that view.
//
// Radiometry. RenderRadiance() gives linear scene radiance in arbitrary units (an LED of
// intensity 1 at 1 m on a white Lambertian surface facing it gives 1/pi): Lambertian plus a
// Blinn-Phong lobe on the object, cast shadows from every surface, each LED a near point light
// (inverse square); its reflection in a mirror sphere is added in closed form (far smaller than a
// pixel, rays would miss it), at the exact point the law of reflection gives. Expose() turns radiance
// into sensor counts: gain, shot noise (Poisson via a Gaussian), read noise, black level,
// clipping, and an optical blur.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/camera.h"
#include "core/config.h"
#include "core/geometry.h"
#include "core/mesh.h"
#include "core/options.h"
#include "core/status.h"
#include "lights/led_ring.h"

namespace m23::virtual_rig {

/// A calibration sphere on the stage.
struct SphereTarget {
  std::string kind = "mirror";                                 ///< "mirror" (chrome) or "matte" (white diffuse).
  Eigen::Vector3d center_in_cam = Eigen::Vector3d(0, 0, 0.6);  ///< Centre in the camera frame, m.
  double radius_m = 0.0125;                                    ///< Radius, m (a 25 mm ball).
  double reflectance = 0.9;                                    ///< mirror: specular reflectance; matte: albedo.

  Status Check(const std::string& field) const;
};

/// One LED of the ring.
struct VirtualLed {
  int channel = 0;                                            ///< Controller channel that lights it.
  Eigen::Vector3d position_in_cam = Eigen::Vector3d::Zero();  ///< m.
  double intensity = 1.0;                                     ///< Radiant intensity, relative units (W/sr).
  Eigen::Vector3d color_rgb = Eigen::Vector3d(1, 1, 1);       ///< Spectral weights on R, G, B.
  double radius_m = 0.004;                                    ///< Emitting disc (seen in the mirror), m.
};

struct VirtualSceneOptions {
  /// The object: a procedural scene name ("bumpy", "sphere", "cube", "vase") or a mesh file (PLY/OBJ),
  /// resolved by ResolveSceneName.
  std::string object = "bumpy";
  int object_level = 6;                ///< Subdivision level of a procedural object (1..8; 6: 81,920 faces).
  double object_radius_m = 0.05;       ///< The object is scaled to this bounding-sphere radius, m.
  double object_distance_m = 0.6;      ///< Camera centre to object centre (on the optical axis), m.
  int views = 2;                       ///< Turntable positions, evenly spaced (>= 1).
  int turntable_steps_per_rev = 3200;  ///< Motor steps per turn of the simulated turntable.
  double turntable_start_deg = 112.5;  ///< Where the table stands at power-up, degrees from its home switch.
  double object_albedo = 0.6;          ///< Lambertian albedo of the object (grey), in (0, 1].
  double object_specular = 0.15;       ///< Blinn-Phong lobe weight (>= 0; 0 is purely Lambertian).
  double object_shininess = 40;        ///< Blinn-Phong exponent (> 0).
  double backdrop_albedo = 0.03;       ///< The dark backdrop's albedo, in [0, 1).
  double backdrop_z_m = 0.8;           ///< The backdrop is the plane z = backdrop_z_m, behind everything, m.
  std::vector<SphereTarget> spheres = DefaultSpheres();  ///< The calibration spheres.
  std::vector<LedRing> rings = DefaultRings();           ///< The LEDs, ring by ring.
  std::vector<double> led_intensities;                   ///< Per LED (channel order) radiant intensity; empty: all 1.
  int width_px = 1024;                                   ///< Image width, pixels.
  int height_px = 768;                                   ///< Image height, pixels.
  double focal_px = 2400;                                ///< Focal length, pixels (principal point at the centre).
  int samples_per_pixel = 4;                             ///< Supersampling: n x n rays per pixel (>= 1).
  double blur_sigma_px = 0.6;                            ///< Optical blur (Gaussian sigma), pixels (>= 0).
  // Sensor.
  double gain_counts = 2.0e5;        ///< Counts per unit of radiance at 1 s (sets the exposure), > 0.
  double electrons_per_count = 0.5;  ///< Conversion used for shot noise (> 0; 0 turns it off is not allowed).
  double read_noise_counts = 2.0;    ///< Read noise sigma, counts (>= 0).
  int black_level = 256;             ///< Sensor black level, counts (>= 0).
  int white_level = 16383;           ///< Sensor saturation, counts (14 bit), > black_level.
  double ambient = 0.0;              ///< Stray light (radiance added everywhere, relative), >= 0.
  // A hand-held flash: fired through the controller's channel `flash_channel` (its sync cord),
  // held by the operator at a different, unknown place for each exposure, within a cone of
  // `flash_cone_deg` about the object-to-camera axis, `flash_min_distance_m` to
  // `flash_max_distance_m` from the object's centre (drawn from the seed and the shot number).
  int flash_channel = -1;              ///< -1: no hand-held flash.
  double flash_cone_deg = 25;          ///< Half-angle of the cone, degrees.
  double flash_inner_deg = 0;          ///< ... and at least this far off the axis, degrees (< flash_cone_deg).
  double flash_min_distance_m = 0.45;  ///< From the object's centre, m.
  double flash_max_distance_m = 0.7;   ///< m (>= flash_min_distance_m).
  double flash_intensity = 1.0;        ///< Radiant intensity, relative (the LEDs' unit).
  uint64_t seed = 1;                   ///< Noise seed (each shot adds its own index).

  static std::vector<SphereTarget> DefaultSpheres();
  static std::vector<LedRing> DefaultRings();
  /// The table's bounds ("virtual.views: must be in [1, 360], got 0"), then the rules across
  /// fields (distances, one intensity per LED, rings without shared channels).
  Status Check() const;
  template <typename Self, typename Visit>
  static void Fields(Self& self, Visit&& visit) {
    visit("object", self.object, Opt().Help("bumpy, sphere, cube, vase, or a mesh file"));
    visit("object_level", self.object_level, Opt().In(1, 8).Help("subdivision level of a procedural object"));
    visit("object_radius_m", self.object_radius_m, Opt().Above(0).Help("bounding-sphere radius, m"));
    visit("object_distance_m", self.object_distance_m, Opt().Above(0).Help("camera to object centre, m"));
    visit("views", self.views, Opt().In(1, 360).Help("turntable positions"));
    visit("turntable_steps_per_rev", self.turntable_steps_per_rev,
          Opt().In(8, 1000000).Help("motor steps per turn of the simulated turntable"));
    visit("turntable_start_deg", self.turntable_start_deg,
          Opt().In(0, 360).Help("where the table stands at power-up, degrees from home"));
    visit("object_albedo", self.object_albedo, Opt().Above(0).AtMost(1).Help("Lambertian albedo"));
    visit("object_specular", self.object_specular, Opt().AtLeast(0).Help("Blinn-Phong lobe weight"));
    visit("object_shininess", self.object_shininess, Opt().Above(0).Help("Blinn-Phong exponent"));
    visit("backdrop_albedo", self.backdrop_albedo, Opt().AtLeast(0).Below(1).Help("the backdrop's albedo"));
    visit("backdrop_z_m", self.backdrop_z_m, Opt().Above(0).Help("the backdrop plane's depth, m"));
    visit("spheres", self.spheres, Opt().Runtime());  // [[virtual.spheres]], read beside the table
    visit("rings", self.rings, Opt().Runtime());      // [[virtual.rings]], LedRing's own fields
    visit("led_intensities", self.led_intensities, Opt().Help("per LED radiant intensity (empty: all 1)"));
    visit("width_px", self.width_px, Opt().In(16, 8192).Help("image width, pixels"));
    visit("height_px", self.height_px, Opt().In(16, 8192).Help("image height, pixels"));
    visit("focal_px", self.focal_px, Opt().Above(0).Help("focal length, pixels"));
    visit("samples_per_pixel", self.samples_per_pixel, Opt().In(1, 16).Help("n x n rays per pixel"));
    visit("blur_sigma_px", self.blur_sigma_px, Opt().AtLeast(0).Help("optical blur sigma, pixels"));
    visit("gain_counts", self.gain_counts, Opt().Above(0).Help("counts per unit radiance at 1 s"));
    visit("electrons_per_count", self.electrons_per_count, Opt().Above(0).Help("for shot noise"));
    visit("read_noise_counts", self.read_noise_counts, Opt().AtLeast(0).Help("read noise sigma, counts"));
    visit("black_level", self.black_level, Opt().AtLeast(0).Help("sensor black level, counts"));
    visit("white_level", self.white_level, Opt().AtMost(65535).Help("sensor saturation, counts (> black_level)"));
    visit("ambient", self.ambient, Opt().AtLeast(0).Help("stray light, relative radiance"));
    visit("flash_channel", self.flash_channel,
          Opt().In(-1, 63).Help("controller channel of a hand-held flash (-1: none)"));
    visit("flash_cone_deg", self.flash_cone_deg,
          Opt().In(0, 80).Help("the flash's cone about the camera axis, degrees"));
    visit("flash_inner_deg", self.flash_inner_deg,
          Opt().In(0, 80).Help("the flash at least this far off the axis, degrees"));
    visit("flash_min_distance_m", self.flash_min_distance_m,
          Opt().Above(0).Help("flash to object centre, at least, m"));
    visit("flash_max_distance_m", self.flash_max_distance_m, Opt().Above(0).Help("flash to object centre, at most, m"));
    visit("flash_intensity", self.flash_intensity, Opt().Above(0).Help("the flash's radiant intensity, relative"));
    visit("seed", self.seed, Opt().Runtime());  // read as an int >= 0 beside the table
  }
  /// The virtual camera: an ideal pinhole, principal point at the image centre.
  CameraIntrinsics Intrinsics() const;
};

/// Reads VirtualSceneOptions from a TOML table (`[virtual]` of a rig config): the scalar fields
/// by name, `[[virtual.spheres]]`, `[[virtual.rings]]`. Check() is not called.
Status ReadVirtualSceneOptions(ConfigSection section, VirtualSceneOptions* options);

/// cam_from_object of turntable position `view` (0-based, < options.views): the object upright
/// (a half turn about x: files are y up, z toward the viewer) at (0, 0, object_distance_m), turned
/// about its vertical axis to the step of that view (TurntableSteps). Needs no scene.
Rigid3d TurntablePose(const VirtualSceneOptions& options, int view);
/// The motor step of turntable position `view` (0-based, < options.views): nearest to
/// view * 360 / views degrees.
int64_t TurntableSteps(const VirtualSceneOptions& options, int view);
/// cam_from_object with the turntable `steps` motor steps from its home (any count; a turn is
/// turntable_steps_per_rev).
Rigid3d TurntablePoseAtSteps(const VirtualSceneOptions& options, int64_t steps);

/// What one sphere looks like from the camera, for tests of the detector.
struct SphereImage {
  Eigen::Vector2d center_px;  ///< Projection of the sphere's centre.
  /// focal * tan(alpha), alpha the half-angle of the cone from the camera tangent to the sphere:
  /// the outline's radius on the optical axis (off axis the outline is an ellipse).
  double radius_px = 0;
};

class VirtualScene {
 public:
  /// Builds the scene (mesh, ray-casting structure). InvalidInput naming the field on bad options.
  static StatusOr<std::unique_ptr<VirtualScene>> Create(const VirtualSceneOptions& options);
  ~VirtualScene();

  const VirtualSceneOptions& options() const { return options_; }
  /// Pinhole intrinsics of the camera (no distortion).
  const CameraIntrinsics& intrinsics() const { return intrinsics_; }
  /// The object mesh in its own frame (scaled, centred at the origin).
  const Mesh& object_mesh() const { return object_; }
  /// cam_from_object for view `view` (0-based).
  Rigid3d ObjectPose(int view) const;
  const std::vector<SphereTarget>& spheres() const { return options_.spheres; }
  /// The LEDs in channel order.
  const std::vector<VirtualLed>& leds() const { return leds_; }
  /// The LED of `channel`, or nullptr.
  const VirtualLed* Led(int channel) const;
  /// Where sphere `index` appears in the image.
  SphereImage SphereInImage(int index) const;
  /// Unit direction from `point_in_cam` toward LED `channel`'s centre.
  Eigen::Vector3d LightDirection(int channel, const Eigen::Vector3d& point_in_cam) const;
  /// Irradiance from LED `channel` at `point_in_cam` on a surface facing it (intensity / d^2).
  double Irradiance(int channel, const Eigen::Vector3d& point_in_cam) const;

  /// Linear radiance, CV_32FC3 (B, G, R), for view `view` with the LEDs of `lit_mask` on (bit i =
  /// channel i; 0 = all dark, leaving only `ambient`).
  cv::Mat RenderRadiance(int view, uint64_t lit_mask) const;
  /// The same with the object at `cam_from_object` (a shot renders the turntable where it stands),
  /// and the hand-held flash, when lit, at `flash_position` (else its nominal place).
  cv::Mat RenderRadianceAt(const Rigid3d& cam_from_object, uint64_t lit_mask,
                           const std::optional<Eigen::Vector3d>& flash_position = std::nullopt) const;
  /// Where the operator holds the hand-held flash for exposure `shot` (camera frame, m).
  Eigen::Vector3d HandheldFlashPosition(uint64_t shot) const;
  /// The truth of one light at `position_in_cam`: its direction and irradiance at each sphere's
  /// centre and its direction at the object (the entries of truth/scene.json's "lights").
  Json LightTruth(int channel, const Eigen::Vector3d& position_in_cam, double intensity,
                  const Eigen::Vector3d& color_rgb) const;
  /// Sensor counts, CV_16UC3 (B, G, R) in [0, white_level], black level included, for an
  /// exposure of `exposure_s`; noise drawn from seed + shot.
  cv::Mat Expose(const cv::Mat& radiance, double exposure_s, uint64_t shot) const;
  /// Truth normals of view `view`, CV_32FC3 unit vectors in the camera frame (x, y, z in channels
  /// 0, 1, 2), zero where the object is not seen; and its mask (CV_8U, 255 on the object).
  void RenderObjectNormals(int view, cv::Mat* normals, cv::Mat* mask) const;

  /// Writes the scene's truth beside a session: truth/scene.json (intrinsics, per view
  /// cam_from_object, spheres, LEDs with their direction and irradiance at each sphere's centre),
  /// truth/object.ply, truth/views/<v>/normals.exr + mask.png. Written aside and moved into
  /// place whole; InvalidInput (nothing written) when dir/truth leads out of `dir`.
  Status WriteTruth(const std::filesystem::path& dir) const;

 private:
  VirtualScene() = default;
  // Adds the closed-form highlight of `led` in mirror sphere `sphere` to `radiance`.
  void AddMirrorHighlight(int sphere, const VirtualLed& led, const Rigid3d& cam_from_object, cv::Mat* radiance) const;
  struct Impl;
  std::unique_ptr<Impl> impl_;
  VirtualSceneOptions options_;
  CameraIntrinsics intrinsics_;
  Mesh object_;
  std::vector<VirtualLed> leds_;
};

}  // namespace m23::virtual_rig
