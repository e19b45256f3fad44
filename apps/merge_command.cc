// merge23d merge: the Merge2-3D pipeline (RunMergePipeline: align, then blend and enhance with
// the maps re-blended on each step's mesh); and the parts alone, exchanging files:
//   align   --mesh COARSE --views DIR [--init POSES | --init-points POINTS] --out POSES.json
//   blend   --mesh COARSE --views DIR --poses POSES.json --out BLENDED.ply (vertex normals and
//           face normals = the blend)
//   enhance --mesh BLENDED.ply --out OUT.ply (the face normals, else the vertex normals, are
//           fixed targets: no re-blending, which only `merge` can do)
#include <iostream>

#include "apps/command.h"
#include "apps/option_flags.h"
#include "core/logging.h"
#include "core/mesh_io.h"
#include "reconstruct/merge.h"
#include "reconstruct/pose_init.h"

namespace m23::apps {
namespace {

struct ViewArgs {
  std::string mesh, views, init, init_points;
  bool true_poses = false;
};

void AddViewOptions(CLI::App* cmd, ViewArgs* args, bool initial_poses) {
  cmd->add_option("--mesh", args->mesh, "coarse mesh (.ply/.obj)")->required();
  cmd->add_option("--views", args->views, "directory of views NNN/ (normals.exr, mask.png, camera.json)")->required();
  if (!initial_poses) return;
  auto* init =
      cmd->add_option("--init", args->init,
                      "JSON {view name: {rotation, translation}} of initial poses (default: each camera.json's "
                      "init; `merge23d align` writes this form)");
  cmd->add_option("--init-points", args->init_points,
                  "JSON {view name: [{pixel: [u, v], point: [x, y, z]}, ...]}: initial poses by solvePnP from 4 or "
                  "more picked 2D-3D correspondences")
      ->excludes(init);
  cmd->add_flag("--true-poses", args->true_poses, "use the views' true poses (simulated scenes), no alignment");
}

struct Inputs {
  Mesh mesh;
  std::vector<ViewInput> views;
};

StatusOr<Inputs> LoadInputs(const ViewArgs& args) {
  Inputs in;
  M23_ASSIGN_OR_RETURN(in.mesh, ReadMesh(args.mesh));
  if (!in.mesh.has_normals()) ComputeVertexNormals(&in.mesh);
  M23_ASSIGN_OR_RETURN(in.views, ReadViews(args.views));
  if (!args.init.empty()) M23_RETURN_IF_ERROR(ReadInitialPoses(args.init, &in.views));
  if (!args.init_points.empty()) {
    M23_ASSIGN_OR_RETURN(const auto points, ReadPointCorrespondences(args.init_points));
    auto log = GetLogger("reconstruct");
    for (auto& view : in.views) {
      const auto it = points.find(view.name);
      if (it == points.end())
        return InvalidInput(args.init_points + ": no correspondences for view '" + view.name + "'");
      auto pose = SolvePoseFromPoints(it->second, view.camera.intrinsics);
      if (!pose.ok()) return pose.status().WithContext(args.init_points + " view " + view.name);
      log->info("view {}: initial pose from {} points, reprojection rms {:.2f} px (max {:.2f})", view.name,
                it->second.size(), pose->rms_reprojection_px, pose->max_reprojection_px);
      view.camera.cam_from_world_init = pose->cam_from_world;
    }
  }
  if (args.true_poses) M23_RETURN_IF_ERROR(StartFromTruePoses(&in.views).WithContext("--true-poses"));
  return in;
}

struct MergeArgs {
  ViewArgs in;
  std::string out;
  bool json = false;
  MergeOptions options;
};

Status RunMergeCommand(const MergeArgs& args) {
  M23_ASSIGN_OR_RETURN(const Inputs in, LoadInputs(args.in));
  MergeOptions options = args.options;
  options.skip_alignment |= args.in.true_poses;  // isolates blending and enhancement from alignment
  M23_ASSIGN_OR_RETURN(const MergeResult result, RunMergePipeline(in.mesh, in.views, options));
  M23_RETURN_IF_ERROR(WriteMeshPly(args.out, result.mesh));
  if (args.json) {
    Json j = result.ToJson(in.views);
    j["output"] = args.out;
    PrintJson(DumpJson(j));
  } else {
    std::cout << "enhanced mesh: " << args.out << "\n";
  }
  return Status::Ok();
}

struct AlignArgs {
  ViewArgs in;
  std::string out;
  bool json = false;
  AlignmentOptions options;
};

Status RunAlignCommand(const AlignArgs& args) {
  M23_ASSIGN_OR_RETURN(const Inputs in, LoadInputs(args.in));
  M23_ASSIGN_OR_RETURN(auto caster, RayCaster::Create(in.mesh));
  M23_ASSIGN_OR_RETURN(const ViewsAlignment result, AlignViews(*caster, in.views, args.options, args.in.true_poses));
  M23_RETURN_IF_ERROR(WriteJsonFile(args.out, result.PosesJson(in.views)));
  if (args.json) {
    PrintJson(DumpJson(Json{{"views", result.ToJson(in.views)}, {"seconds", result.seconds}, {"output", args.out}}));
  } else {
    std::cout << "poses: " << args.out << "\n";
  }
  return Status::Ok();
}

struct BlendArgs {
  ViewArgs in;
  std::string poses, out;
  bool json = false;
  BlendingOptions options;
  SubdivisionOptions subdivision;
};

Status RunBlendCommand(const BlendArgs& args) {
  M23_ASSIGN_OR_RETURN(Inputs in, LoadInputs(args.in));
  M23_RETURN_IF_ERROR(ReadInitialPoses(args.poses, &in.views));
  const std::vector<AlignedView> views = ToAlignedViews(in.views);
  // Subdivision (off unless --subdivide-px) returns the mesh as it is when nothing is long.
  M23_ASSIGN_OR_RETURN(const SubdivisionResult finer,
                       SubdivideForViews(in.mesh, views, args.options, args.subdivision));
  M23_ASSIGN_OR_RETURN(auto caster, RayCaster::Create(finer.mesh));
  M23_ASSIGN_OR_RETURN(const BlendResult blend, BlendNormals(*caster, views, args.options));
  Mesh blended = caster->mesh();
  blended.normals = blend.normals;
  blended.face_normals = blend.face_normals;
  M23_RETURN_IF_ERROR(WriteMeshPly(args.out, blended));
  if (args.json) {
    Json j = blend.ToJson();
    j["output"] = args.out;
    PrintJson(DumpJson(j));
  } else {
    std::cout << "blended normals: " << args.out << "\n";
  }
  return Status::Ok();
}

struct EnhanceArgs {
  std::string mesh, out;
  bool json = false;
  EnhancementOptions options;
};

Status RunEnhanceCommand(const EnhanceArgs& args) {
  M23_ASSIGN_OR_RETURN(Mesh mesh, ReadMesh(args.mesh));
  if (!mesh.has_face_normals() && !mesh.has_normals()) {
    return InvalidInput(args.mesh + ": no face or vertex normals (the targets): give the output of `merge23d blend`");
  }
  const FaceTargets targets =
      mesh.has_face_normals() ? FaceTargets{mesh.face_normals, {}} : FaceTargetsFromVertexNormals(mesh, mesh.normals);
  mesh.normals.clear();  // the targets, not the geometry's normals
  mesh.face_normals.clear();
  M23_ASSIGN_OR_RETURN(const EnhancementResult result, EnhanceGeometry(mesh, targets, args.options));
  M23_RETURN_IF_ERROR(WriteMeshPly(args.out, result.mesh));
  if (args.json) {
    Json j = result.ToJson();
    j["output"] = args.out;
    PrintJson(DumpJson(j));
  } else {
    std::cout << "enhanced mesh: " << args.out << "\n";
  }
  return Status::Ok();
}

}  // namespace

void RegisterMerge(CLI::App& app, Runner* run) {
  auto merge = std::make_shared<MergeArgs>();
  CLI::App* cmd = app.add_subcommand("merge", "Align normal maps to a coarse mesh, blend them, enhance the geometry");
  AddViewOptions(cmd, &merge->in, true);
  cmd->add_option("--out", merge->out, "enhanced mesh (.ply)")->required();
  cmd->add_flag("--json", merge->json, "print per-view alignment, errors against true poses, timings");
  AddOptionFlags(cmd, &merge->options, "merge");
  AddOptionFlags(cmd, &merge->options.subdivision, "blend");
  AddOptionFlags(cmd, &merge->options.snapping, "snap");
  AddOptionFlags(cmd, &merge->options.alignment, "align");
  AddOptionFlags(cmd, &merge->options.blending, "blend");
  AddOptionFlags(cmd, &merge->options.enhancement, "enhance");
  cmd->callback([run, merge] { *run = [merge] { return RunMergeCommand(*merge); }; });

  auto align = std::make_shared<AlignArgs>();
  cmd = app.add_subcommand("align", "Align each normal map to the coarse mesh; write the poses");
  AddViewOptions(cmd, &align->in, true);
  cmd->add_option("--out", align->out, "poses JSON {view name: {rotation, translation}}")->required();
  cmd->add_flag("--json", align->json, "print per-view energy, overlap, evaluations, errors against true poses");
  AddOptionFlags(cmd, &align->options, "align");
  cmd->callback([run, align] { *run = [align] { return RunAlignCommand(*align); }; });

  auto blend = std::make_shared<BlendArgs>();
  cmd = app.add_subcommand("blend", "Blend the aligned normal maps on the mesh; write the mesh with them as normals");
  AddViewOptions(cmd, &blend->in, false);
  cmd->add_option("--poses", blend->poses, "poses JSON, as `merge23d align` writes it")->required();
  cmd->add_option("--out", blend->out, "the mesh with the blended normals (.ply)")->required();
  cmd->add_flag("--json", blend->json, "print how many faces and vertices the maps saw, timing");
  AddOptionFlags(cmd, &blend->options, "blend");
  AddOptionFlags(cmd, &blend->subdivision, "blend");
  cmd->callback([run, blend] { *run = [blend] { return RunBlendCommand(*blend); }; });

  auto enhance = std::make_shared<EnhanceArgs>();
  cmd =
      app.add_subcommand("enhance", "Move the vertices so the surface carries the mesh's face normals (fixed targets)");
  cmd->add_option("--mesh", enhance->mesh,
                  "mesh whose face normals (else vertex normals) are the targets (`merge23d blend`'s output)")
      ->required();
  cmd->add_option("--out", enhance->out, "enhanced mesh (.ply)")->required();
  cmd->add_flag("--json", enhance->json, "print each step's costs and timing");
  AddOptionFlags(cmd, &enhance->options, "enhance");
  cmd->callback([run, enhance] { *run = [enhance] { return RunEnhanceCommand(*enhance); }; });
}

}  // namespace m23::apps
