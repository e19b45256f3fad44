// Alignment of a normal map to a mesh: the 6-DoF camera pose that makes the mesh's rendered
// normals agree with the photometric normals (Merge2-3D, Berkiten et al., section 3.1).
//
// Energy (docs/algorithms.md): over the union U of the pixels the map covers and the pixels the
// mesh covers at pose p,
//   E(p) = ( sum_{x in both} rho(1 - n_mesh(x; p) . n_map(x)) + |U \ both| ) / |U|,
//   rho(d) = d / (d + s),  s = 1 - cos(sigma_deg),
// so an agreeing pixel costs about 0, a disagreeing one at most 1, and a pixel only one of the
// two covers costs 1: sliding the mesh off the map, which would shrink the overlap, never pays.
// The pose is the initial one composed with a rigid motion of the object about its
// bounding-sphere centre c, x -> R(omega)(x - c) + c + t, so rotation and translation are
// decoupled; Nelder-Mead (OpenCV's DownhillSolver) minimises E over (omega, t), coarse to fine
// over an image pyramid, with restarts around the best point at each level. Views tied by a rig
// share one such motion and minimise the mean of their energies (AlignRigidly). A result whose
// energy did not go down keeps the initial pose and says why.
#pragma once

#include <string>
#include <vector>

#include "core/camera.h"
#include "core/config.h"
#include "core/geometry.h"
#include "core/image_io.h"
#include "core/json.h"
#include "core/options.h"
#include "core/raycaster.h"
#include "core/status.h"

namespace m23 {

struct AlignmentOptions {
  /// Expected initial rotation error, degrees (> 0): sizes the initial simplex.
  double initial_rot_deg = 5.0;
  /// Expected initial translation error, fraction of the object size (> 0).
  double initial_trans_frac = 0.05;
  /// Width of the robust loss, degrees (> 0).
  double sigma_deg = 10.0;
  /// Width of the coarsest pyramid level, pixels (>= 32); levels halve down to it.
  int coarsest_width = 128;
  /// Finest level used: 0 the full map, 1 half of it, ... (>= 0).
  int finest_level = 1;
  /// Nelder-Mead restarts per level around the best point (>= 0).
  int restarts = 1;
  /// Function evaluations per Nelder-Mead run (>= 50).
  int max_evaluations = 300;
  /// A Nelder-Mead run also stops once its simplex fits within this many degrees of rotation and
  /// as many units of translation, a unit being initial_trans_frac / initial_rot_deg of the size
  /// (with the defaults 0.002 deg and 2e-5 of the size, a tenth of the accuracy asked of an
  /// alignment: measured, the last half of a run to the fixed tolerance moved the pose by less).
  /// Either way a run stops when its energies agree to 1e-7, or after max_evaluations. 0: the
  /// simplex too must shrink to 1e-7, which in practice never stops a run: as before issue 15 up
  /// to rounding (the reference of `bench align --reference`). In [0, 1].
  double pose_tolerance_deg = 0.002;
  /// The map is low-passed before comparing (masked Gaussian of this many mean edge lengths of the
  /// mesh, projected at the object's distance): a coarse mesh cannot show detail finer than a few
  /// of its edges, and comparing it with detail it lacks only adds noise to the energy (>= 0).
  double map_blur_edges = 4.0;
  /// How that low-pass weighs the map's pixels: `image` (every pixel alike) or `surface` (each by
  /// the surface area it shows, 1 / max(n . v, 0.1)). A surface seen obliquely covers few pixels
  /// for its area, so the image-weighted low-pass of a rough surface leans toward the viewer, away
  /// from the coarse mesh's normals, and pulls the pose toward the camera (docs/algorithms.md).
  /// `auto` (the default): `surface` for a view aligned on its own, `image` for views aligned
  /// jointly (AlignRigidly with several views), where that pull cancels between views around the
  /// object and the surface weights measured worse (docs/algorithms.md, "The floor").
  std::string map_blur_weights = "auto";
  /// Whether the low-pass weighs by surface area when `views` views are aligned together.
  bool SurfaceWeightedBlur(size_t views) const {
    return map_blur_weights == "surface" || (map_blur_weights == "auto" && views == 1);
  }
  /// Weight of a prior on the object's depth (>= 0; 0: none): w ((z - z0) / (initial_trans_frac
  /// size))^2 is added to E, z the camera-frame depth of the object's centre, z0 at the initial
  /// pose. A normal map constrains depth only through perspective (the object's apparent size);
  /// with a long lens E is nearly flat along it and the optimiser wanders, so the initial pose's
  /// depth, trusted to within the expected initial error, decides where the data do not.
  double depth_prior_weight = 0.0;
  /// Minimum fraction of the map's pixels the mesh must cover at the start (in (0, 1)).
  double min_initial_overlap = 0.2;
  /// Normals of the rendered mesh compared with the map: `smooth` (interpolated vertex normals, for
  /// a coarse mesh against a low-passed map) or `face` (each face's own normal, for a mesh whose
  /// faces were fitted to the maps, as the later passes of the merge pipeline align on).
  std::string mesh_normals = "smooth";
  /// Views tied by the rig (AlignViews): one object motion for every view (AlignRigidly), as for
  /// a turntable session whose view angles and camera are known. Views whose camera.json says
  /// `tied` are aligned so without it.
  bool tied = false;
  /// Cast rays only where the mesh can appear (RayCaster::ImageSpans): the same energy from
  /// fewer rays. False renders every pixel (the reference of `bench align --reference`).
  bool bounded_render = true;
  /// Cast each row's rays 8 at a time (Embree's ray packets): the same hits up to rounding on
  /// shared edges, faster. False casts them one at a time.
  bool packet_rays = true;
  /// Render only the normals and the mask into reused buffers (RayCaster::RenderNormals). False
  /// renders every output of RayCaster::Render for every pixel, one ray at a time, and ignores the
  /// two settings above: the alignment as it was before issue 15 (`bench align --reference`).
  bool lean_render = true;
  /// Pixel subsampling while Nelder-Mead runs: the finest level scores 1/fine_pixel_step of its
  /// pixels, each coarser level half as few steps (down to every pixel; the coarsest always all).
  /// The start's and the result's energies are always scored on every pixel. In [1, 16].
  int fine_pixel_step = 1;

  Status Check() const;
  /// The fields, once (core/options.h): the `[align]` table, its CLI flags, bounds and help.
  template <typename Self, typename Visit>
  static void Fields(Self& self, Visit&& visit) {
    visit("initial_rot_deg", self.initial_rot_deg,
          Opt().Above(0).AtMost(90).Flag("--init-rot-deg").Help("expected initial rotation error, degrees"));
    visit("initial_trans_frac", self.initial_trans_frac,
          Opt().Above(0).AtMost(1).Flag("--init-trans-frac").Help("expected initial translation error, of the size"));
    visit("sigma_deg", self.sigma_deg,
          Opt().Above(0).Below(90).Flag("--sigma-deg").Help("width of the robust loss, degrees"));
    visit("coarsest_width", self.coarsest_width, Opt().In(32, 8192).Help("coarsest pyramid level's width, pixels"));
    visit("finest_level", self.finest_level,
          Opt().In(0, 16).Flag("--finest-level").Help("finest pyramid level aligned (0: full size)"));
    visit("restarts", self.restarts, Opt().In(0, 100).Help("Nelder-Mead restarts per level"));
    visit("max_evaluations", self.max_evaluations, Opt().In(50, 1000000).Help("evaluations per Nelder-Mead run"));
    visit("pose_tolerance_deg", self.pose_tolerance_deg,
          Opt()
              .In(0, 1)
              .Flag("--pose-tolerance-deg")
              .Help("Nelder-Mead stops once its simplex is this small, degrees "
                    "(0: the fixed 1e-7 used before)"));
    visit("map_blur_edges", self.map_blur_edges,
          Opt().In(0, 100).Flag("--blur-edges").Help("map low-pass, mean edge lengths of the mesh"));
    visit("map_blur_weights", self.map_blur_weights,
          Opt()
              .OneOf({"auto", "image", "surface"})
              .Flag("--blur-weights")
              .Help("map low-pass weights: every pixel alike (image), by the surface area it shows (surface), "
                    "or auto (surface for a view aligned alone, image for tied views)"));
    visit("depth_prior_weight", self.depth_prior_weight,
          Opt().AtLeast(0).Flag("--depth-prior").Help("weight of the prior on the initial pose's depth"));
    visit("min_initial_overlap", self.min_initial_overlap,
          Opt().Above(0).Below(1).Help("fraction of the map the mesh must cover at the start"));
    visit("mesh_normals", self.mesh_normals, Opt().OneOf({"smooth", "face"}).Help("normals of the rendered mesh"));
    visit("tied", self.tied,
          Opt().Flag("--tied").Help("views tied by the rig (turntable, one camera): one object pose for all (also "
                                    "camera.json's \"tied\")"));
    visit("bounded_render", self.bounded_render,
          Opt().Untracked().Help("cast rays only where the mesh can appear (the same energy from fewer rays)"));
    visit("packet_rays", self.packet_rays,
          Opt().Untracked().Help("cast rays 8 at a time in Embree's packets (the same hits, faster)"));
    visit("lean_render", self.lean_render,
          Opt().Untracked().Help("render only normals and mask (false: every output of the full render)"));
    visit(
        "fine_pixel_step", self.fine_pixel_step,
        Opt().In(1, 16).Flag("--fine-pixel-step").Help("pixel subsampling of the finest level while Nelder-Mead runs"));
  }
};

struct AlignmentResult {
  Rigid3d cam_from_world;     ///< The aligned pose.
  double energy = 0;          ///< E at the finest level.
  double initial_energy = 0;  ///< E at the initial pose, finest level.
  double overlap = 0;         ///< Fraction of the map's pixels the mesh covers.
  int evaluations = 0;        ///< Renders, all levels.
  int64_t rays = 0;           ///< Rays cast, all levels (of every view, when tied).
  double seconds = 0;
  /// Energy went down and the overlap is sound; otherwise the pose is the initial one, kept.
  bool usable = false;
  std::string reason;  ///< Why the initial pose was kept (empty when usable).

  Json ToJson() const;
};

/// Aligns one view. `map` and `intrinsics` must have the same size; `caster` is the mesh's,
/// built once and shared by every view and evaluation.
/// `shown_face_normals` as in AlignmentView.
StatusOr<AlignmentResult> AlignView(const RayCaster& caster, const NormalMap& map, const CameraIntrinsics& intrinsics,
                                    const Rigid3d& cam_from_world_init, const AlignmentOptions& options,
                                    const std::vector<Eigen::Vector3f>* shown_face_normals = nullptr);

/// One view of a rigid alignment.
struct AlignmentView {
  const NormalMap* map = nullptr;  ///< Must outlive the call.
  CameraIntrinsics intrinsics;     ///< Of the map's size.
  Rigid3d cam_from_world_init;
  /// Optional, with `mesh_normals = "face"`: the normal shown for each mesh face (world frame) in
  /// place of its own, e.g. what the other views' maps say there (must outlive the call).
  const std::vector<Eigen::Vector3f>* shown_face_normals = nullptr;
};

/// Views aligned by one object motion M (about the object's centre, in world coordinates): view
/// v's pose is cam_from_world_init_v * M. With one view that is the view's own 6-DoF pose; with
/// several it is the rig-tied mode, where the views' relative poses are known (a turntable's
/// angles, one camera) and only the object's pose is not, so the depth of one view is the
/// lateral position of another.
struct RigidAlignment {
  Rigid3d object_motion;  ///< Identity when the start was kept.
  std::vector<AlignmentResult> views;
  double energy = 0, initial_energy = 0;  ///< Mean over the views, finest level.
  int evaluations = 0;                    ///< Of the joint energy (each renders every view).
  int64_t rays = 0;                       ///< Rays cast, all levels and views.
  double seconds = 0;
  bool usable = false;
  std::string reason;  ///< Why the start was kept (empty when usable).
};

/// Minimises the mean of the views' energies over the object motion (the pyramid, Nelder-Mead
/// and restarts as for one view); keeps the start unless the energy went down and every map
/// stays covered. Errors name the view.
StatusOr<RigidAlignment> AlignRigidly(const RayCaster& caster, const std::vector<AlignmentView>& views,
                                      const AlignmentOptions& options);

/// How AlignmentEnergy renders the mesh and which pixels it scores.
struct EnergyRender {
  bool face_normals = false;  ///< Each face's own normal, else interpolated vertex normals.
  bool bounded = true;        ///< Rays only inside RayCaster::ImageSpans (the same energy, fewer rays).
  int pixel_step = 1;         ///< > 1: only the pixels with (x + y) % pixel_step == 0.
  bool packets = true;        ///< Rays 8 at a time (the same hits up to edge rounding, faster).
  bool lean = true;           ///< False: RayCaster::Render, every pixel (the three above ignored).
  /// With `face_normals` and `lean`: one normal per mesh face shown in place of its own.
  const std::vector<Eigen::Vector3f>* shown_face_normals = nullptr;
};

/// What one evaluation of the alignment energy saw.
struct EnergyStats {
  double overlap = 0;  ///< Fraction of the map's pixels (of those scored) the mesh covers.
  int64_t rays = 0;    ///< Rays cast.
};

/// The alignment energy of one pose; `stats` (optional) receives what it saw.
double AlignmentEnergy(const RayCaster& caster, const NormalMap& map, const CameraIntrinsics& intrinsics,
                       const Rigid3d& cam_from_world, double sigma_deg, const EnergyRender& render = {},
                       EnergyStats* stats = nullptr);

/// Masked Gaussian blur of a normal map (normals renormalised; the mask unchanged). With
/// `surface_weights` (the map's camera, of the map's size) each pixel counts by the surface area
/// it shows up to the depth's square, 1 / max(n . v, 0.1) for its normal n and the unit vector v
/// toward the camera (grazing pixels, and any noise turned away, count as 0.1); otherwise every
/// pixel alike.
NormalMap BlurNormalMap(const NormalMap& map, double sigma_px, const CameraIntrinsics* surface_weights = nullptr);

/// Downsamples a normal map by 2 (normals averaged over valid pixels and renormalised, a pixel
/// valid when all four were).
NormalMap DownsampleNormalMap(const NormalMap& map);

}  // namespace m23
