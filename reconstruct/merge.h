// The Merge2-3D pipeline: align every view, blend the maps on the surface, enhance the geometry,
// re-blending the maps on each enhanced mesh. The one assembly of the method: `merge23d merge`,
// `merge23d process` and `merge23d bench paper` all run RunMergePipeline.
//
//   for pass = 1 .. passes:
//     align every view on the current mesh (pass 1: the coarse mesh from the initial poses, the
//       maps low-passed; later passes: the enhanced mesh from the previous poses, unblurred, each
//       view against the other views' maps on its faces when the views are aligned one by one)
//     (pass 1 only) subdivide where the maps are denser than the mesh (off by default)
//     for step = 1 .. enhancement.iterations:
//       blend the maps on the current mesh (per-face targets, reconstruct/blending.h)
//       one enhancement step toward them, anchored to the coarse mesh (reconstruct/enhancement.h)
//       snap the vertices onto the maps' creases, except after the last step (reconstruct/snapping.h)
//
// Re-blending matters because the maps are sampled where the mesh is: on the coarse mesh a
// pixel lands on the face its ray meets there, not on the face it shows, and the targets are
// blurred accordingly; each step's mesh is nearer the truth, so its targets are sharper.
#pragma once

#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "core/config.h"
#include "core/json.h"
#include "core/mesh.h"
#include "core/options.h"
#include "reconstruct/alignment.h"
#include "reconstruct/blending.h"
#include "reconstruct/enhancement.h"
#include "reconstruct/snapping.h"
#include "reconstruct/subdivision.h"
#include "reconstruct/synthetic.h"

namespace m23 {

/// A view as stored on disk (DIR/NNN/ with normals.exr, mask.png, camera.json).
struct ViewInput {
  std::string name;
  NormalMap map;
  ViewCamera camera;
  cv::Mat confidence;  ///< Photometric-stereo confidence (confidence.exr) when the view has one.
};

/// Reads every view directory under `views_dir`, in name order (confidence.exr too, when there).
/// Errors name the file.
StatusOr<std::vector<ViewInput>> ReadViews(const std::filesystem::path& views_dir);

struct MergeOptions {
  AlignmentOptions alignment;
  /// Applied to the first pass's mesh before its first blend (off by default).
  SubdivisionOptions subdivision;
  BlendingOptions blending;
  EnhancementOptions enhancement;
  SnappingOptions snapping;
  /// Skip alignment and use each view's initial pose as it is.
  bool skip_alignment = false;
  /// Passes of align, then `enhancement.iterations` steps of blend and enhance (>= 0). From the
  /// second on, each view is re-aligned on the previous pass's mesh, from its previous pose.
  /// 0 (the default): kIndependentViewPasses when the views are aligned one by one, 1 when they
  /// are tied by the rig or not aligned (`skip_alignment`). A view aligned alone on the coarse
  /// mesh ends 0.4 to 1 degree off; each later pass re-aligns it on the enhanced mesh, which shows
  /// detail the coarse one lacks (0.2 to 0.5 degree after three), and steps again. Tied views end
  /// within 0.1 degree after one pass, and on the demo session a second pass made the normals
  /// worse. Three passes measured better than two on every scene and seed tried, a fourth gained
  /// under 0.012 of the coarse rms for another pass's time (docs/algorithms.md, The pipeline).
  int passes = 0;
  static constexpr int kIndependentViewPasses = 3;
  /// The passes run for views that are `tied` (resolves 0 as above), and which rule gave them.
  struct PassCount {
    int passes = 1;
    const char* reason = "";
  };
  PassCount PassesFor(bool tied) const {
    if (passes > 0) return {passes, "as configured"};
    if (skip_alignment) return {1, "the poses given"};
    if (tied) return {1, "views tied by the rig"};
    return {kIndependentViewPasses, "views aligned one by one"};
  }
  /// Alignment of the later passes: the map's low-pass in mean edge lengths (>= 0), and the
  /// expected remaining error that sizes the simplex (> 0).
  double refine_blur_edges = 0.0;
  double refine_rot_deg = 1.0;
  double refine_trans_frac = 0.01;
  /// ... and the normals rendered there (AlignmentOptions::mesh_normals) with refine_targets =
  /// `mesh`: the enhanced mesh's faces were fitted to the maps, so its face normals are what the
  /// maps show. With `other_views` the faces are always rendered flat (a face's normal from the
  /// other views' samples, or its own).
  std::string refine_mesh_normals = "face";
  /// ... against which faces' normals, for views aligned one by one: `mesh` (the enhanced mesh's
  /// own) or `other_views` (each face's as the other views' maps show it, OtherViewsFaceNormals;
  /// the mesh's own where no other view sees the face). With `mesh` a view meets the detail it
  /// put on the mesh itself, at its own (wrong) pose, and stays near it; `other_views` (the
  /// default) measured better on five of six paper-protocol runs (docs/algorithms.md, Alignment,
  /// Later passes).
  std::string refine_targets = "other_views";
  /// Weight of the enhancement's normal and orientation terms at the faces no map saw, that is
  /// no pixel of any map fell on (in [0, 1]; 1, the default: as much as a face that was seen).
  /// The blend gives such a face the mesh's own normal, so at full weight it holds its orientation
  /// while its seen neighbours move, and the strips beside what the maps saw lag behind; 0.3
  /// measured better at 1 to 2 pixels per face, worse where faces are smaller than a pixel (many
  /// then get no pixel though they are in view); with 0 nothing keeps them from folding
  /// (docs/algorithms.md, Enhancement, Faces no map saw).
  double unseen_face_weight = 1.0;

  Status Check() const;
  /// Reads `[align]`, `[blend]` (with `max_edge_px`, `max_subdivision_rounds`), `[enhance]`,
  /// `[snap]` and `[merge]` (the fields below) of a TOML document.
  void ReadConfig(ConfigSection root);
  /// Every field, grouped as ReadConfig reads them; with kTrackedOnly, what a stamp hashes.
  Json ToJson(OptionFieldsJson which = OptionFieldsJson::kAll) const;
  /// The `[merge]` table's fields, once.
  template <typename Self, typename Visit>
  static void Fields(Self& self, Visit&& visit) {
    visit("passes", self.passes,
          Opt()
              .In(0, 20)
              .Flag("--passes")
              .Help("passes of alignment then blend-enhance steps, each aligning on the previous pass's mesh "
                    "(0: 3 for views aligned one by one, 1 for tied views or given poses)"));
    visit("skip_alignment", self.skip_alignment,
          Opt().Flag("--skip-alignment").Help("use the initial poses as they are"));
    visit("refine_blur_edges", self.refine_blur_edges,
          Opt().In(0, 100).Help("later passes' map low-pass, mean edge lengths"));
    visit("refine_rot_deg", self.refine_rot_deg,
          Opt().Above(0).AtMost(90).Help("later passes' expected rotation error, degrees"));
    visit("refine_trans_frac", self.refine_trans_frac,
          Opt().Above(0).AtMost(1).Help("later passes' expected translation error, of the size"));
    visit("refine_mesh_normals", self.refine_mesh_normals,
          Opt()
              .OneOf({"smooth", "face"})
              .Help("normals rendered in the later passes' alignment (refine_targets = mesh)"));
    visit("unseen_face_weight", self.unseen_face_weight,
          Opt()
              .In(0, 1)
              .Flag("--unseen-face-weight")
              .Help("weight of the faces no map saw in the enhancement (1: as the seen ones)"));
    visit("refine_targets", self.refine_targets,
          Opt()
              .OneOf({"mesh", "other_views"})
              .Flag("--refine-targets")
              .Help("what the later passes align each view against: the mesh's face normals, or the other views' "
                    "maps on the faces"));
  }
};

/// How far an estimated pose is from the truth, as an object motion about the centre.
struct PoseError {
  double rotation_deg = 0;
  double translation_frac = 0;  ///< Of the object size (bounding-sphere diameter).
};
PoseError ComparePoses(const Rigid3d& cam_from_world, const Rigid3d& cam_from_world_true, const Sphere& sphere);

/// The alignment of every view.
struct ViewsAlignment {
  std::vector<AlignmentResult> alignments;
  std::vector<std::optional<PoseError>> pose_errors;  ///< Where the true pose is known.
  double seconds = 0;
  bool tied = false;  ///< Aligned jointly, by one object motion (AlignRigidly).
  /// Per view: the alignment's fields, `name`, and `rotation_error_deg` and
  /// `translation_error_frac` where the true pose is known.
  Json ToJson(const std::vector<ViewInput>& views) const;
  /// {name: cam_from_world}: the one pose-file form (`--init`, `--poses`, `[align] init_poses`).
  Json PosesJson(const std::vector<ViewInput>& views) const;
  /// The worst rotation and translation errors over the views with a known true pose.
  PoseError Worst() const;
};

/// Whether `views` are aligned jointly: `options.tied`, or every view's camera says tied (some but
/// not all is an error).
StatusOr<bool> ViewsAreTied(const std::vector<ViewInput>& views, const AlignmentOptions& options);

/// Aligns every view from its `camera.cam_from_world_init` (or takes that pose as it is with
/// `skip_alignment`): jointly, by one object motion, when `options.tied` or every view's camera
/// is tied (some but not all is an error), else each on its own. Errors name the view.
/// `shown_face_normals` (optional, one set per view; views aligned one by one) are the normals each
/// view is aligned against (AlignmentView).
StatusOr<ViewsAlignment> AlignViews(const RayCaster& caster, const std::vector<ViewInput>& views,
                                    const AlignmentOptions& options, bool skip_alignment = false,
                                    const std::vector<std::vector<Eigen::Vector3f>>* shown_face_normals = nullptr);

/// The views with their aligned poses, as BlendNormals takes them.
std::vector<AlignedView> ToAlignedViews(const std::vector<ViewInput>& views, const ViewsAlignment& alignment);
/// The views at their `cam_from_world_init` poses (poses already aligned, e.g. read from a file).
std::vector<AlignedView> ToAlignedViews(const std::vector<ViewInput>& views);
/// A simulated scene's views at their true poses, with no confidence map.
std::vector<AlignedView> ToAlignedViews(const SyntheticScene& scene);
/// A simulated scene's views as ReadViews gives them (named as on disk): from their initial poses,
/// the true poses recorded, not tied, with no confidence map.
std::vector<ViewInput> ToViewInputs(const SyntheticScene& scene);
/// Makes every view start from its recorded true pose; an error names a view that has none.
Status StartFromTruePoses(std::vector<ViewInput>* views);

/// Reads a {view name: cam_from_world} pose file; every view must have one (extra names are an
/// error too, so a file for another session is not taken by mistake). Errors name the file and
/// the view.
StatusOr<std::vector<Rigid3d>> ReadPoseFile(const std::filesystem::path& path, const std::vector<ViewInput>& views);
/// Sets each view's initial pose from such a file.
Status ReadInitialPoses(const std::filesystem::path& path, std::vector<ViewInput>* views);

/// One align, blend and enhance pass.
struct MergePass {
  double worst_rotation_error_deg = 0, worst_translation_error_frac = 0;  ///< Where true poses are known.
  double align_seconds = 0, blend_seconds = 0, enhance_seconds = 0, snap_seconds = 0;
  int vertices = 0;  ///< Of the mesh blended and enhanced (after any subdivision).
  std::vector<EnhancementStep> steps;
  std::vector<SnappingResult> snaps;
  Json ToJson() const;
};

struct MergeResult {
  Mesh mesh;                 ///< The enhanced mesh.
  ViewsAlignment alignment;  ///< Of the last pass.
  /// The first blend (on the first pass's mesh, at its aligned poses): what the baselines of
  /// `bench paper` receive, and what `merge23d blend` writes.
  BlendResult first_blend;
  Mesh first_mesh;  ///< The mesh of that blend (the coarse mesh, subdivided when asked).
  std::vector<MergePass> passes;
  double align_seconds = 0, blend_seconds = 0, enhance_seconds = 0, snap_seconds = 0;  ///< Over all passes.
  Json ToJson(const std::vector<ViewInput>& views) const;
};

/// The enhancement's targets from a blend: its face normals, each weighted 1 where some map saw
/// the face and `unseen_face_weight` where none did (MergeOptions::unseen_face_weight; no weights
/// at all when it is 1, which is the same).
FaceTargets TargetsOfBlend(BlendResult blend, double unseen_face_weight);

/// Progress of a pipeline: (steps done, steps in all, what).
using MergeProgress = std::function<void(int, int, const std::string&)>;

/// The pipeline of the header on `coarse` from each view's `cam_from_world_init`. When
/// `first_alignment` is given it stands for the first pass's alignment (e.g. a process step that
/// has it already): the result is the same as aligning here.
StatusOr<MergeResult> RunMergePipeline(const Mesh& coarse, const std::vector<ViewInput>& views,
                                       const MergeOptions& options, const ViewsAlignment* first_alignment = nullptr,
                                       const MergeProgress& progress = nullptr);

}  // namespace m23
