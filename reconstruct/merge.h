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
#include "reconstruct/synthetic.h"

namespace m23 {

/// A view as stored on disk (DIR/NNN/ with normals.exr, mask.png, camera.json).
struct ViewInput {
  std::string name;
  NormalMap map;
  ViewCamera camera;
};

/// Reads every view directory under `views_dir`, in name order. Errors name the file.
StatusOr<std::vector<ViewInput>> ReadViews(const std::filesystem::path& views_dir);

struct MergeOptions {
  AlignmentOptions alignment;
  BlendingOptions blending;
  EnhancementOptions enhancement;
  /// Skip alignment and use each view's initial pose as it is.
  bool skip_alignment = false;

  Status Check() const;
};

/// How far an estimated pose is from the truth, as an object motion about the centre.
struct PoseError {
  double rotation_deg = 0;
  double translation_frac = 0;  ///< Of the object size (bounding-sphere diameter).
};
PoseError ComparePoses(const Rigid3d& cam_from_world, const Rigid3d& cam_from_world_true, const Sphere& sphere);

struct MergeResult {
  std::vector<AlignmentResult> alignments;
  std::vector<std::optional<PoseError>> pose_errors;  ///< Where the true pose is known.
  BlendResult blend;
  EnhancementResult enhancement;
  double align_seconds = 0, blend_seconds = 0, enhance_seconds = 0;
  Json ToJson(const std::vector<ViewInput>& views) const;
};

StatusOr<MergeResult> RunMerge(const Mesh& coarse, const std::vector<ViewInput>& views, const MergeOptions& options);

}  // namespace m23
