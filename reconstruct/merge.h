// The Merge2-3D pipeline: align every view, blend the maps on the surface, enhance the geometry.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "core/json.h"
#include "core/mesh.h"
#include "reconstruct/alignment.h"
#include "reconstruct/blending.h"
#include "reconstruct/enhancement.h"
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
  /// Applied to the aligned mesh before each blend (off by default).
  SubdivisionOptions subdivision;
  BlendingOptions blending;
  EnhancementOptions enhancement;
  /// Skip alignment and use each view's initial pose as it is.
  bool skip_alignment = false;
  /// Passes of align, blend, enhance (>= 1). From the second on, each view is re-aligned on the
  /// previous pass's enhanced mesh, from its previous pose, then the maps are blended and the
  /// geometry enhanced again on that mesh: the enhanced mesh shows the detail the coarse one
  /// lacks, which biases the first alignment, and its vertices sit nearer the true surface, so
  /// the maps are sampled at the right places.
  int rounds = 3;
  /// Alignment of the later passes: the map's low-pass in mean edge lengths (>= 0), and the
  /// expected remaining error that sizes the simplex (> 0).
  double refine_blur_edges = 0.0;
  double refine_rot_deg = 1.0;
  double refine_trans_frac = 0.01;

  Status Check() const;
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
  /// Per view: the alignment's fields, `name`, and `rotation_error_deg` and
  /// `translation_error_frac` where the true pose is known.
  Json ToJson(const std::vector<ViewInput>& views) const;
  /// {name: cam_from_world}: the form `--init` and `--poses` read.
  Json PosesJson(const std::vector<ViewInput>& views) const;
};

/// Aligns every view from its `camera.cam_from_world_init` (or takes that pose as it is with
/// `skip_alignment`). Errors name the view.
StatusOr<ViewsAlignment> AlignViews(const RayCaster& caster, const std::vector<ViewInput>& views,
                                    const AlignmentOptions& options, bool skip_alignment = false);

/// The views with their aligned poses, as BlendNormals takes them.
std::vector<AlignedView> ToAlignedViews(const std::vector<ViewInput>& views, const ViewsAlignment& alignment);
/// The views at their `cam_from_world_init` poses (poses already aligned, e.g. read from a file).
std::vector<AlignedView> ToAlignedViews(const std::vector<ViewInput>& views);

/// Sets each view's initial pose from a {name: cam_from_world} file (`--init`, or `merge23d
/// align`'s output). Every view must have one; errors name the file and the view.
Status ReadInitialPoses(const std::filesystem::path& path, std::vector<ViewInput>* views);

/// One align-blend-enhance pass.
struct MergeRound {
  double worst_rotation_error_deg = 0, worst_translation_error_frac = 0;  ///< Where true poses are known.
  double align_seconds = 0, blend_seconds = 0, enhance_seconds = 0;
  double enhancement_final_cost = 0;
  int vertices = 0;  ///< Of the mesh blended and enhanced (after any subdivision).
  Json ToJson() const;
};

struct MergeResult {
  ViewsAlignment alignment;  ///< Of the last pass.
  BlendResult blend;         ///< Of the last pass.
  EnhancementResult enhancement;
  std::vector<MergeRound> rounds;
  double align_seconds = 0, blend_seconds = 0, enhance_seconds = 0;  ///< Over all passes.
  Json ToJson(const std::vector<ViewInput>& views) const;
};

/// `options.rounds` passes of align, blend, enhance, the first on `coarse` from each view's initial
/// pose, the later ones as RefineMerge.
StatusOr<MergeResult> RunMerge(const Mesh& coarse, const std::vector<ViewInput>& views, const MergeOptions& options);

/// `passes` refinement passes after a first one: each re-aligns every view on `enhanced` (the
/// previous pass's mesh) from its `cam_from_world_init` (the previous pass's pose) with the
/// `refine_*` alignment settings, blends the maps on that mesh and enhances it again.
StatusOr<MergeResult> RefineMerge(const Mesh& enhanced, std::vector<ViewInput> views, const MergeOptions& options,
                                  int passes);

}  // namespace m23
