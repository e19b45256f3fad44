#include "reconstruct/merge.h"

#include <algorithm>
#include <chrono>
#include <future>

#include "core/heap_retention.h"
#include "core/logging.h"
#include "core/progress.h"
#include "core/time.h"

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
  M23_RETURN_IF_ERROR(alignment.Check().WithContext("align"));
  M23_RETURN_IF_ERROR(blending.Check().WithContext("blend"));
  M23_RETURN_IF_ERROR(subdivision.Check().WithContext("blend"));
  M23_RETURN_IF_ERROR(enhancement.Check().WithContext("enhance"));
  M23_RETURN_IF_ERROR(snapping.Check().WithContext("snap"));
  M23_RETURN_IF_ERROR(CheckOptionFields(*this).WithContext("merge"));
  return Status::Ok();
}

void MergeOptions::ReadConfig(ConfigSection root) {
  ReadOptionFields(root.Section("align"), &alignment);
  ConfigSection blend = root.Section("blend");
  ReadOptionFields(blend, &blending);
  ReadOptionFields(blend, &subdivision);
  ReadOptionFields(root.Section("enhance"), &enhancement);
  ReadOptionFields(root.Section("snap"), &snapping);
  ReadOptionFields(root.Section("merge"), this);
}

Json MergeOptions::ToJson(OptionFieldsJson which) const {
  Json blend = OptionFieldsToJson(blending, which);
  blend.update(OptionFieldsToJson(subdivision, which));
  return {{"align", OptionFieldsToJson(alignment, which)},
          {"blend", blend},
          {"enhance", OptionFieldsToJson(enhancement, which)},
          {"snap", OptionFieldsToJson(snapping, which)},
          {"merge", OptionFieldsToJson(*this, which)}};
}

FaceTargets TargetsOfBlend(BlendResult blend, double unseen_face_weight) {
  FaceTargets targets{std::move(blend.face_normals), {}};
  if (unseen_face_weight != 1.0) {
    targets.weights.resize(blend.views_per_face.size());
    for (size_t f = 0; f < targets.weights.size(); ++f)
      targets.weights[f] = blend.views_per_face[f] > 0 ? 1.0 : unseen_face_weight;
  }
  return targets;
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

PoseError ViewsAlignment::Worst() const {
  PoseError worst;
  for (const auto& error : pose_errors) {
    if (!error) continue;
    worst.rotation_deg = std::max(worst.rotation_deg, error->rotation_deg);
    worst.translation_frac = std::max(worst.translation_frac, error->translation_frac);
  }
  return worst;
}

Json MergePass::ToJson() const {
  Json steps_json = Json::array(), snaps_json = Json::array();
  for (const auto& s : steps) steps_json.push_back(s.ToJson());
  for (const auto& s : snaps) snaps_json.push_back(s.ToJson());
  return {{"worst_rotation_error_deg", worst_rotation_error_deg},
          {"worst_translation_error_frac", worst_translation_error_frac},
          {"vertices", vertices},
          {"steps", steps_json},
          {"snaps", snaps_json},
          {"seconds",
           {{"align", align_seconds}, {"blend", blend_seconds}, {"enhance", enhance_seconds}, {"snap", snap_seconds}}}};
}

Json MergeResult::ToJson(const std::vector<ViewInput>& views) const {
  Json per_pass = Json::array();
  for (const MergePass& p : passes) per_pass.push_back(p.ToJson());
  return {{"views", alignment.ToJson(views)},
          {"first_blend", first_blend.ToJson()},
          {"vertices", mesh.vertices.size()},
          {"passes", per_pass},
          {"seconds",
           {{"align", align_seconds}, {"blend", blend_seconds}, {"enhance", enhance_seconds}, {"snap", snap_seconds}}}};
}

StatusOr<std::vector<Rigid3d>> ReadPoseFile(const fs::path& path, const std::vector<ViewInput>& views) {
  M23_ASSIGN_OR_RETURN(const Json poses, ReadJsonFile(path));
  if (!poses.is_object()) return InvalidInput(path.string() + ": expected an object {view name: pose}");
  std::vector<Rigid3d> out;
  for (const auto& view : views) {
    if (!poses.contains(view.name)) return InvalidInput(path.string() + ": no pose for view '" + view.name + "'");
    M23_ASSIGN_OR_RETURN(Rigid3d pose, Rigid3dFromJson(poses[view.name], path.string() + " view " + view.name));
    out.push_back(pose);
  }
  for (const auto& [name, value] : poses.items()) {
    bool known = false;
    for (const auto& view : views) known |= view.name == name;
    if (!known) return InvalidInput(path.string() + ": pose for view '" + name + "', which is not one of the views");
  }
  return out;
}

Status ReadInitialPoses(const fs::path& path, std::vector<ViewInput>* views) {
  M23_ASSIGN_OR_RETURN(const std::vector<Rigid3d> poses, ReadPoseFile(path, *views));
  for (size_t i = 0; i < views->size(); ++i) (*views)[i].camera.cam_from_world_init = poses[i];
  return Status::Ok();
}

StatusOr<bool> ViewsAreTied(const std::vector<ViewInput>& views, const AlignmentOptions& options) {
  size_t tied_cameras = 0;
  for (const ViewInput& view : views) tied_cameras += view.camera.tied;
  if (tied_cameras != 0 && tied_cameras != views.size()) {
    return InvalidInput("alignment: " + std::to_string(tied_cameras) + " of " + std::to_string(views.size()) +
                        " views' camera.json say tied: either all views are tied by the rig or none");
  }
  return options.tied || tied_cameras != 0;
}

StatusOr<ViewsAlignment> AlignViews(const RayCaster& caster, const std::vector<ViewInput>& views,
                                    const AlignmentOptions& options, bool skip_alignment,
                                    const std::vector<std::vector<Eigen::Vector3f>>* shown_face_normals) {
  M23_RETURN_IF_ERROR(options.Check());
  if (shown_face_normals != nullptr && shown_face_normals->size() != views.size())
    return InvalidInput("alignment: shown normals for " + std::to_string(shown_face_normals->size()) + " of " +
                        std::to_string(views.size()) + " views");
  if (views.empty()) return InvalidInput("alignment: no views");
  auto log = GetLogger("reconstruct");
  const auto start = std::chrono::steady_clock::now();
  const Sphere& sphere = caster.bounding_sphere();
  M23_ASSIGN_OR_RETURN(const bool tied, ViewsAreTied(views, options));
  ViewsAlignment result;
  result.tied = !skip_alignment && tied;
  if (skip_alignment) {
    for (const ViewInput& view : views) {
      AlignmentResult alignment;
      alignment.cam_from_world = view.camera.cam_from_world_init;
      alignment.usable = true;
      result.alignments.push_back(alignment);
    }
  } else if (result.tied) {
    std::vector<AlignmentView> targets;
    for (const ViewInput& view : views)
      targets.push_back({&view.map, view.camera.intrinsics, view.camera.cam_from_world_init});
    M23_ASSIGN_OR_RETURN(RigidAlignment joint, AlignRigidly(caster, targets, options));
    log->info("tied alignment of {} views: energy {:.4f} -> {:.4f}, {} evaluations, {:.1f} s{}", views.size(),
              joint.initial_energy, joint.energy, joint.evaluations, joint.seconds,
              joint.usable ? "" : ": " + joint.reason);
    result.alignments = std::move(joint.views);
  } else {
    Progress progress("aligning views", static_cast<int64_t>(views.size()));
    for (size_t i = 0; i < views.size(); ++i) {
      const ViewInput& view = views[i];
      auto aligned_view = AlignView(caster, view.map, view.camera.intrinsics, view.camera.cam_from_world_init, options,
                                    shown_face_normals != nullptr ? &(*shown_face_normals)[i] : nullptr);
      if (!aligned_view.ok()) return aligned_view.status().WithContext("view " + view.name);
      if (!aligned_view->usable) log->warn("view {}: {}", view.name, aligned_view->reason);
      result.alignments.push_back(*aligned_view);
      progress.Step();
    }
  }
  for (size_t i = 0; i < views.size(); ++i) {
    std::optional<PoseError> error;
    if (views[i].camera.cam_from_world_true) {
      error = ComparePoses(result.alignments[i].cam_from_world, *views[i].camera.cam_from_world_true, sphere);
      log->info("view {}: energy {:.4f} -> {:.4f}, rotation error {:.3f} deg, translation error {:.5f} of the size",
                views[i].name, result.alignments[i].initial_energy, result.alignments[i].energy, error->rotation_deg,
                error->translation_frac);
      // The error as an object motion in the world frame: shared by every view, it is the gauge the
      // coarse mesh sets; differing, the views disagree with one another.
      const Rigid3d motion = views[i].camera.cam_from_world_true->Inverse() * result.alignments[i].cam_from_world;
      const Eigen::AngleAxisd turn(motion.rotation);
      const Eigen::Vector3d omega = turn.axis() * turn.angle() * (180 / M_PI);
      const Eigen::Vector3d shift = (motion * sphere.center - sphere.center) / (2 * sphere.radius);
      log->debug(
          "view {}: error as an object motion: rotation ({:.3f}, {:.3f}, {:.3f}) deg, centre moved ({:.5f}, "
          "{:.5f}, {:.5f}) of the size",
          views[i].name, omega.x(), omega.y(), omega.z(), shift.x(), shift.y(), shift.z());
    }
    result.pose_errors.push_back(error);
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

std::vector<AlignedView> ToAlignedViews(const std::vector<ViewInput>& views) {
  std::vector<AlignedView> aligned;
  for (const ViewInput& v : views)
    aligned.push_back({v.map, v.camera.intrinsics, v.camera.cam_from_world_init, v.confidence});
  return aligned;
}

std::vector<AlignedView> ToAlignedViews(const SyntheticScene& scene) {
  std::vector<AlignedView> aligned;
  for (const SyntheticView& v : scene.views) aligned.push_back({v.normal_map, v.intrinsics, v.cam_from_world_true, {}});
  return aligned;
}

std::vector<ViewInput> ToViewInputs(const SyntheticScene& scene) {
  std::vector<ViewInput> views;
  for (size_t i = 0; i < scene.views.size(); ++i) {
    const SyntheticView& v = scene.views[i];
    views.push_back({ViewDirName(static_cast<int>(i)),
                     v.normal_map,
                     ViewCamera{v.intrinsics, v.cam_from_world_init, v.cam_from_world_true},
                     {}});
  }
  return views;
}

Status StartFromTruePoses(std::vector<ViewInput>* views) {
  for (ViewInput& view : *views) {
    if (!view.camera.cam_from_world_true) return InvalidInput("view " + view.name + " has no true pose");
    view.camera.cam_from_world_init = *view.camera.cam_from_world_true;
  }
  return Status::Ok();
}

StatusOr<MergeResult> RunMergePipeline(const Mesh& coarse_in, const std::vector<ViewInput>& views_in,
                                       const MergeOptions& options, const ViewsAlignment* first_alignment,
                                       const MergeProgress& progress) {
  M23_RETURN_IF_ERROR(options.Check());
  M23_RETURN_IF_ERROR(ValidateMesh(coarse_in, "merge: the coarse mesh"));
  if (views_in.empty()) return InvalidInput("merge: no views");
  if (first_alignment && first_alignment->alignments.size() != views_in.size()) {
    return InvalidInput("merge: the given alignment has " + std::to_string(first_alignment->alignments.size()) +
                        " poses for " + std::to_string(views_in.size()) + " views");
  }
  // Every step allocates and frees the same large buffers again: keep them (core/heap_retention.h).
  const ScopedHeapRetention keep_freed_memory;
  auto log = GetLogger("reconstruct");
  M23_ASSIGN_OR_RETURN(const bool tied, ViewsAreTied(views_in, options.alignment));
  const MergeOptions::PassCount pass_count = options.PassesFor(tied);
  const int passes = pass_count.passes;
  log->info("merge: {} pass{} ({})", passes, passes == 1 ? "" : "es", pass_count.reason);
  const int iterations = options.enhancement.iterations;
  const int total = passes * (1 + iterations);
  int done = 0;
  auto tick = [&](const std::string& what) {
    if (progress) progress(++done, total, what);
  };
  Mesh mesh = coarse_in;
  mesh.normals.clear();
  mesh.face_normals.clear();
  ComputeVertexNormals(&mesh);
  std::vector<ViewInput> views = views_in;
  std::vector<Eigen::Vector3d> anchor = mesh.vertices;
  std::optional<DisplacementHighPass> high_pass;
  std::future<StatusOr<DisplacementHighPass>> high_pass_made;
  std::vector<Eigen::Vector3d> anchor_normals;
  std::vector<Eigen::Vector3d> last_blend;  // where the next blend's solve starts
  EnhancementFactorCache factor_cache;
  SnappingTopology snapping_topology;
  BlendingTopology blending_topology;
  MergeResult result;
  int step_index = 0;  // the position-weight schedule runs on across passes
  for (int pass = 0; pass < passes; ++pass) {
    MergePass stats;
    // Alignment.
    auto t0 = std::chrono::steady_clock::now();
    M23_ASSIGN_OR_RETURN(auto caster, RayCaster::Create(mesh));
    if (pass == 0 && first_alignment) {
      result.alignment = *first_alignment;
    } else {
      AlignmentOptions alignment = options.alignment;
      if (pass > 0) {
        alignment.map_blur_edges = options.refine_blur_edges;
        alignment.initial_rot_deg = options.refine_rot_deg;
        alignment.initial_trans_frac = options.refine_trans_frac;
        alignment.mesh_normals = options.refine_mesh_normals;
      }
      std::vector<std::vector<Eigen::Vector3f>> shown;
      if (pass > 0 && !tied && !options.skip_alignment && options.refine_targets == "other_views") {
        M23_ASSIGN_OR_RETURN(shown, OtherViewsFaceNormals(*caster, ToAlignedViews(views), options.blending));
        alignment.mesh_normals = "face";  // what the others show is one normal per face
      }
      M23_ASSIGN_OR_RETURN(result.alignment, AlignViews(*caster, views, alignment, options.skip_alignment,
                                                        shown.empty() ? nullptr : &shown));
    }
    stats.align_seconds = SecondsSince(t0);
    const PoseError worst = result.alignment.Worst();
    stats.worst_rotation_error_deg = worst.rotation_deg;
    stats.worst_translation_error_frac = worst.translation_frac;
    for (size_t i = 0; i < views.size(); ++i)
      views[i].camera.cam_from_world_init = result.alignment.alignments[i].cam_from_world;
    const std::vector<AlignedView> aligned = ToAlignedViews(views);
    tick("pass " + std::to_string(pass + 1) + ": aligned");
    // Subdivision, on the first pass only: the anchor is the subdivided coarse mesh.
    if (pass == 0 && options.subdivision.max_edge_px > 0) {
      M23_ASSIGN_OR_RETURN(const SubdivisionResult finer,
                           SubdivideForViews(mesh, aligned, options.blending, options.subdivision));
      if (finer.split_edges > 0) {
        mesh = finer.mesh;
        mesh.normals.clear();
        ComputeVertexNormals(&mesh);
        anchor = mesh.vertices;
      }
    }
    if (pass == 0) {  // the mesh is still the anchor
      // The low-band filter is made on another thread beside the first blend, which does not need
      // it; the first step waits for its symbolic analysis (which it shares), and its numeric
      // factorisation runs on beside that step's own until the step applies it (Create). Two
      // factorisations at once take a core each: BLAS runs on the calling thread
      // (sparse_cholesky.cc), where OpenBLAS's own threads had made a step's 3.3 s into 14.7 s.
      // It reads the anchor, which nothing changes until the first step.
      high_pass_made = std::async(std::launch::async, [&mesh, &options] {
        return DisplacementHighPass::Create(mesh, options.enhancement.anchor_wavelength_frac,
                                            options.enhancement.anchor_field);
      });
      // What a face folded over where no map sees it falls back on in the blend.
      anchor_normals = FaceNormals(mesh);
    }
    stats.vertices = static_cast<int>(mesh.vertices.size());
    for (int step = 0; step < iterations; ++step) {
      auto t1 = std::chrono::steady_clock::now();
      M23_ASSIGN_OR_RETURN(caster, RayCaster::Create(mesh));
      M23_ASSIGN_OR_RETURN(BlendResult blend,
                           BlendNormals(*caster, aligned, options.blending, &anchor_normals,
                                        last_blend.empty() ? nullptr : &last_blend, &blending_topology));
      last_blend = blend.face_normals;
      // Its acceleration structure is not read again: freed before the step's factorisation and
      // the snapping's own caster (the 1,000,000-vertex merge: 3480 MiB at peak against 3690).
      caster.reset();
      stats.blend_seconds += SecondsSince(t1);
      if (pass == 0 && step == 0) {
        result.first_mesh = mesh;
        result.first_blend = blend;
      }
      auto t2 = std::chrono::steady_clock::now();
      if (high_pass_made.valid()) {
        M23_ASSIGN_OR_RETURN(high_pass, high_pass_made.get());
        // The `normal` motion's steps have the filter's pattern: its analysis serves them.
        factor_cache.AdoptAnalysis(high_pass->TakeAnalysis());
      }
      const FaceTargets targets = TargetsOfBlend(std::move(blend), options.unseen_face_weight);
      Mesh next;
      M23_ASSIGN_OR_RETURN(const EnhancementStep enhanced,
                           EnhanceStep(mesh, anchor, targets, options.enhancement.PositionWeightAt(step_index++),
                                       options.enhancement, &*high_pass, &factor_cache, &next));
      mesh = std::move(next);
      stats.steps.push_back(enhanced);
      stats.enhance_seconds += SecondsSince(t2);
      const bool last = pass + 1 == passes && step + 1 == iterations;
      if (options.snapping.enabled && !last) {
        auto t3 = std::chrono::steady_clock::now();
        M23_ASSIGN_OR_RETURN(const SnappingResult snap,
                             SnapToMaps(&mesh, aligned, options.blending, options.snapping, &snapping_topology));
        stats.snaps.push_back(snap);
        stats.snap_seconds += SecondsSince(t3);
      }
      tick("pass " + std::to_string(pass + 1) + ": step " + std::to_string(step + 1));
    }
    log->info("merge pass {}: align {:.1f} s, blend {:.1f} s, enhance {:.1f} s, snap {:.1f} s, {} vertices", pass + 1,
              stats.align_seconds, stats.blend_seconds, stats.enhance_seconds, stats.snap_seconds, stats.vertices);
    result.align_seconds += stats.align_seconds;
    result.blend_seconds += stats.blend_seconds;
    result.enhance_seconds += stats.enhance_seconds;
    result.snap_seconds += stats.snap_seconds;
    result.passes.push_back(std::move(stats));
  }
  result.mesh = std::move(mesh);
  return result;
}

}  // namespace m23
