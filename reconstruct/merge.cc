#include "reconstruct/merge.h"

#include <algorithm>
#include <chrono>

#include "core/logging.h"
#include "core/progress.h"

namespace m23 {
namespace fs = std::filesystem;

StatusOr<std::vector<ViewInput>> ReadViews(const fs::path& views_dir) {
  std::error_code ec;
  if (!fs::is_directory(views_dir, ec)) return NotFound(views_dir.string() + ": no such views directory");
  std::vector<fs::path> dirs;
  for (const auto& entry : fs::directory_iterator(views_dir, ec)) {
    if (entry.is_directory() && fs::exists(entry.path() / "camera.json")) dirs.push_back(entry.path());
  }
  std::sort(dirs.begin(), dirs.end());
  if (dirs.empty()) return InvalidInput(views_dir.string() + ": no view directories (NNN/ with camera.json) in it");
  std::vector<ViewInput> views;
  for (const auto& dir : dirs) {
    ViewInput view;
    view.name = dir.filename().string();
    M23_ASSIGN_OR_RETURN(view.camera, ReadViewCamera(dir / "camera.json"));
    const fs::path mask = fs::exists(dir / "mask.png") ? dir / "mask.png" : fs::path();
    M23_ASSIGN_OR_RETURN(view.map, ReadNormalMap(dir / "normals.exr", mask));
    if (view.map.normals.cols != view.camera.intrinsics.width ||
        view.map.normals.rows != view.camera.intrinsics.height) {
      return InvalidInput((dir / "normals.exr").string() + ": the map is " + std::to_string(view.map.normals.cols) +
                          "x" + std::to_string(view.map.normals.rows) + " but camera.json says " +
                          std::to_string(view.camera.intrinsics.width) + "x" +
                          std::to_string(view.camera.intrinsics.height));
    }
    if (cv::countNonZero(view.map.mask) == 0) return InvalidInput((dir / "normals.exr").string() + ": no valid pixel");
    views.push_back(std::move(view));
  }
  return views;
}

Status MergeOptions::Check() const {
  M23_RETURN_IF_ERROR(alignment.Check().WithContext("alignment"));
  M23_RETURN_IF_ERROR(blending.Check().WithContext("blending"));
  return enhancement.Check().WithContext("enhancement");
}

PoseError ComparePoses(const Rigid3d& estimate, const Rigid3d& truth, const Sphere& sphere) {
  // The object motion M with estimate = truth * M.
  const Rigid3d motion = truth.Inverse() * estimate;
  PoseError error;
  error.rotation_deg = RotationDifferenceDeg(Eigen::Quaterniond::Identity(), motion.rotation);
  error.translation_frac = (motion * sphere.center - sphere.center).norm() / (2 * sphere.radius);
  return error;
}

Json MergeResult::ToJson(const std::vector<ViewInput>& views) const {
  Json per_view = Json::array();
  for (size_t i = 0; i < alignments.size(); ++i) {
    Json v = alignments[i].ToJson();
    v["name"] = views[i].name;
    if (pose_errors[i]) {
      v["rotation_error_deg"] = pose_errors[i]->rotation_deg;
      v["translation_error_frac"] = pose_errors[i]->translation_frac;
    }
    per_view.push_back(v);
  }
  return {{"views", per_view},
          {"blend", blend.ToJson()},
          {"enhancement", enhancement.ToJson()},
          {"seconds", {{"align", align_seconds}, {"blend", blend_seconds}, {"enhance", enhance_seconds}}}};
}

StatusOr<MergeResult> RunMerge(const Mesh& coarse, const std::vector<ViewInput>& views, const MergeOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
  if (views.empty()) return InvalidInput("merge: no views");
  auto log = GetLogger("reconstruct");
  M23_ASSIGN_OR_RETURN(auto caster, RayCaster::Create(coarse));
  const Sphere sphere = BoundingSphere(coarse.vertices);
  MergeResult result;
  std::vector<AlignedView> aligned;
  auto t0 = std::chrono::steady_clock::now();
  {
    Progress progress("aligning views", static_cast<int64_t>(views.size()));
    for (const ViewInput& view : views) {
      AlignmentResult alignment;
      if (options.skip_alignment) {
        alignment.cam_from_world = view.camera.cam_from_world_init;
        alignment.usable = true;
      } else {
        auto aligned_view =
            AlignView(*caster, view.map, view.camera.intrinsics, view.camera.cam_from_world_init, options.alignment);
        if (!aligned_view.ok()) return aligned_view.status().WithContext("view " + view.name);
        alignment = *aligned_view;
      }
      std::optional<PoseError> error;
      if (view.camera.cam_from_world_true) {
        error = ComparePoses(alignment.cam_from_world, *view.camera.cam_from_world_true, sphere);
        log->info("view {}: energy {:.4f} -> {:.4f}, rotation error {:.3f} deg, translation error {:.5f} of the size",
                  view.name, alignment.initial_energy, alignment.energy, error->rotation_deg, error->translation_frac);
      }
      result.alignments.push_back(alignment);
      result.pose_errors.push_back(error);
      aligned.push_back({view.map, view.camera.intrinsics, alignment.cam_from_world, {}});
      progress.Step();
    }
  }
  auto t1 = std::chrono::steady_clock::now();
  M23_ASSIGN_OR_RETURN(result.blend, BlendNormals(*caster, aligned, options.blending));
  auto t2 = std::chrono::steady_clock::now();
  M23_ASSIGN_OR_RETURN(result.enhancement, EnhanceGeometry(caster->mesh(), result.blend.normals, options.enhancement));
  auto t3 = std::chrono::steady_clock::now();
  result.align_seconds = std::chrono::duration<double>(t1 - t0).count();
  result.blend_seconds = std::chrono::duration<double>(t2 - t1).count();
  result.enhance_seconds = std::chrono::duration<double>(t3 - t2).count();
  return result;
}

}  // namespace m23
