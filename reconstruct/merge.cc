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
    if (fs::exists(dir / "confidence.exr")) {
      M23_ASSIGN_OR_RETURN(view.confidence, ReadFloatImage(dir / "confidence.exr"));
      if (view.confidence.size() != view.map.normals.size()) {
        return InvalidInput((dir / "confidence.exr").string() + ": not the size of normals.exr");
      }
    }
    views.push_back(std::move(view));
  }
  return views;
}

Status MergeOptions::Check() const {
  M23_RETURN_IF_ERROR(alignment.Check().WithContext("alignment"));
  M23_RETURN_IF_ERROR(blending.Check().WithContext("blending"));
  M23_RETURN_IF_ERROR(subdivision.Check().WithContext("subdivision"));
  if (rounds < 1) return InvalidInput("rounds: must be at least 1");
  if (!(refine_blur_edges >= 0)) return InvalidInput("refine_blur_edges: must be >= 0");
  if (!(refine_rot_deg > 0)) return InvalidInput("refine_rot_deg: must be > 0 degrees");
  if (!(refine_trans_frac > 0)) return InvalidInput("refine_trans_frac: must be > 0");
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

Json ViewsAlignment::ToJson(const std::vector<ViewInput>& views) const {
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
  return per_view;
}

Json ViewsAlignment::PosesJson(const std::vector<ViewInput>& views) const {
  Json poses = Json::object();
  for (size_t i = 0; i < alignments.size(); ++i) poses[views[i].name] = Rigid3dToJson(alignments[i].cam_from_world);
  return poses;
}

Json MergeRound::ToJson() const {
  return {{"worst_rotation_error_deg", worst_rotation_error_deg},
          {"worst_translation_error_frac", worst_translation_error_frac},
          {"enhancement_final_cost", enhancement_final_cost},
          {"vertices", vertices},
          {"seconds", {{"align", align_seconds}, {"blend", blend_seconds}, {"enhance", enhance_seconds}}}};
}

Json MergeResult::ToJson(const std::vector<ViewInput>& views) const {
  Json per_round = Json::array();
  for (const MergeRound& r : rounds) per_round.push_back(r.ToJson());
  return {{"views", alignment.ToJson(views)},
          {"blend", blend.ToJson()},
          {"enhancement", enhancement.ToJson()},
          {"rounds", per_round},
          {"seconds", {{"align", align_seconds}, {"blend", blend_seconds}, {"enhance", enhance_seconds}}}};
}

Status ReadInitialPoses(const fs::path& path, std::vector<ViewInput>* views) {
  M23_ASSIGN_OR_RETURN(const Json poses, ReadJsonFile(path));
  if (!poses.is_object()) return InvalidInput(path.string() + ": expected an object {view name: pose}");
  for (auto& view : *views) {
    if (!poses.contains(view.name)) return InvalidInput(path.string() + ": no pose for view '" + view.name + "'");
    M23_ASSIGN_OR_RETURN(view.camera.cam_from_world_init,
                         Rigid3dFromJson(poses[view.name], path.string() + " view " + view.name));
  }
  return Status::Ok();
}

StatusOr<ViewsAlignment> AlignViews(const RayCaster& caster, const std::vector<ViewInput>& views,
                                    const AlignmentOptions& options, bool skip_alignment) {
  M23_RETURN_IF_ERROR(options.Check());
  if (views.empty()) return InvalidInput("alignment: no views");
  auto log = GetLogger("reconstruct");
  const auto start = std::chrono::steady_clock::now();
  const Sphere sphere = BoundingSphere(caster.mesh().vertices);
  ViewsAlignment result;
  Progress progress("aligning views", static_cast<int64_t>(views.size()));
  for (const ViewInput& view : views) {
    AlignmentResult alignment;
    if (skip_alignment) {
      alignment.cam_from_world = view.camera.cam_from_world_init;
      alignment.usable = true;
    } else {
      auto aligned_view = AlignView(caster, view.map, view.camera.intrinsics, view.camera.cam_from_world_init, options);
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
    progress.Step();
  }
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

std::vector<AlignedView> ToAlignedViews(const std::vector<ViewInput>& views, const ViewsAlignment& alignment) {
  std::vector<AlignedView> aligned;
  for (size_t i = 0; i < views.size(); ++i)
    aligned.push_back(
        {views[i].map, views[i].camera.intrinsics, alignment.alignments[i].cam_from_world, views[i].confidence});
  return aligned;
}

namespace {

// One align-blend-enhance pass on `mesh` from each view's initial pose; appends to `result`.
Status MergePass(const Mesh& mesh, const std::vector<ViewInput>& views, const AlignmentOptions& alignment,
                 const MergeOptions& options, MergeResult* result) {
  M23_ASSIGN_OR_RETURN(auto caster, RayCaster::Create(mesh));
  MergeRound pass;
  M23_ASSIGN_OR_RETURN(result->alignment, AlignViews(*caster, views, alignment, options.skip_alignment));
  pass.align_seconds = result->alignment.seconds;
  for (const auto& error : result->alignment.pose_errors) {
    if (!error) continue;
    pass.worst_rotation_error_deg = std::max(pass.worst_rotation_error_deg, error->rotation_deg);
    pass.worst_translation_error_frac = std::max(pass.worst_translation_error_frac, error->translation_frac);
  }
  auto t1 = std::chrono::steady_clock::now();
  const std::vector<AlignedView> aligned = ToAlignedViews(views, result->alignment);
  if (options.subdivision.max_edge_px > 0) {
    M23_ASSIGN_OR_RETURN(const SubdivisionResult finer,
                         SubdivideForViews(caster->mesh(), aligned, options.blending, options.subdivision));
    if (finer.split_edges > 0) {
      M23_ASSIGN_OR_RETURN(caster, RayCaster::Create(finer.mesh));
    }
  }
  pass.vertices = static_cast<int>(caster->mesh().vertices.size());
  M23_ASSIGN_OR_RETURN(result->blend, BlendNormals(*caster, aligned, options.blending));
  auto t2 = std::chrono::steady_clock::now();
  M23_ASSIGN_OR_RETURN(result->enhancement,
                       EnhanceGeometry(caster->mesh(), result->blend.normals, options.enhancement));
  auto t3 = std::chrono::steady_clock::now();
  pass.blend_seconds = std::chrono::duration<double>(t2 - t1).count();
  pass.enhance_seconds = std::chrono::duration<double>(t3 - t2).count();
  pass.enhancement_final_cost = result->enhancement.final_cost;
  result->align_seconds += pass.align_seconds;
  result->blend_seconds += pass.blend_seconds;
  result->enhance_seconds += pass.enhance_seconds;
  result->rounds.push_back(pass);
  GetLogger("reconstruct")
      ->info("merge pass: align {:.1f} s, blend {:.1f} s, enhance {:.1f} s, {} vertices", pass.align_seconds,
             pass.blend_seconds, pass.enhance_seconds, pass.vertices);
  return Status::Ok();
}

// The next pass starts from this pass's poses.
void AdvancePoses(const ViewsAlignment& alignment, std::vector<ViewInput>* views) {
  for (size_t i = 0; i < views->size(); ++i)
    (*views)[i].camera.cam_from_world_init = alignment.alignments[i].cam_from_world;
}

}  // namespace

std::vector<AlignedView> ToAlignedViews(const std::vector<ViewInput>& views) {
  std::vector<AlignedView> aligned;
  for (const ViewInput& v : views)
    aligned.push_back({v.map, v.camera.intrinsics, v.camera.cam_from_world_init, v.confidence});
  return aligned;
}

StatusOr<MergeResult> RefineMerge(const Mesh& enhanced, std::vector<ViewInput> views, const MergeOptions& options,
                                  int passes) {
  M23_RETURN_IF_ERROR(options.Check());
  if (views.empty()) return InvalidInput("merge: no views");
  AlignmentOptions alignment = options.alignment;
  alignment.map_blur_edges = options.refine_blur_edges;
  alignment.initial_rot_deg = options.refine_rot_deg;
  alignment.initial_trans_frac = options.refine_trans_frac;
  MergeResult result;
  Mesh mesh = enhanced;
  for (int pass = 0; pass < passes; ++pass) {
    M23_RETURN_IF_ERROR(MergePass(mesh, views, alignment, options, &result));
    mesh = result.enhancement.mesh;
    AdvancePoses(result.alignment, &views);
  }
  return result;
}

StatusOr<MergeResult> RunMerge(const Mesh& coarse, const std::vector<ViewInput>& views, const MergeOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
  if (views.empty()) return InvalidInput("merge: no views");
  MergeResult result;
  M23_RETURN_IF_ERROR(MergePass(coarse, views, options.alignment, options, &result));
  if (options.rounds == 1) return result;
  // The later passes start from these poses, on this mesh.
  std::vector<ViewInput> next = views;
  AdvancePoses(result.alignment, &next);
  M23_ASSIGN_OR_RETURN(MergeResult refined, RefineMerge(result.enhancement.mesh, next, options, options.rounds - 1));
  refined.rounds.insert(refined.rounds.begin(), result.rounds.begin(), result.rounds.end());
  refined.align_seconds += result.align_seconds;
  refined.blend_seconds += result.blend_seconds;
  refined.enhance_seconds += result.enhance_seconds;
  return refined;
}

}  // namespace m23
