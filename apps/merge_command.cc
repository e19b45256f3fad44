// merge23d merge: align, blend and enhance (the Merge2-3D pipeline).
#include <iostream>

#include "apps/command.h"
#include "core/logging.h"
#include "core/mesh_io.h"
#include "reconstruct/merge.h"

namespace m23::apps {
namespace {

struct MergeArgs {
  std::string mesh, views, init, out;
  bool json = false;
  bool true_poses = false;
  MergeOptions options;
};

Status RunMergeCommand(const MergeArgs& args) {
  M23_ASSIGN_OR_RETURN(Mesh coarse, ReadMesh(args.mesh));
  if (!coarse.has_normals()) ComputeVertexNormals(&coarse);
  M23_ASSIGN_OR_RETURN(std::vector<ViewInput> views, ReadViews(args.views));
  if (!args.init.empty()) {
    // {"000": {"rotation": ..., "translation": ...}, ...}: initial poses by view name.
    M23_ASSIGN_OR_RETURN(const Json poses, ReadJsonFile(args.init));
    for (auto& view : views) {
      if (!poses.contains(view.name)) return InvalidInput(args.init + ": no pose for view '" + view.name + "'");
      M23_ASSIGN_OR_RETURN(view.camera.cam_from_world_init,
                           Rigid3dFromJson(poses[view.name], args.init + " view " + view.name));
    }
  }
  MergeOptions options = args.options;
  if (args.true_poses) {
    // Isolates blending and enhancement from alignment (simulated views only).
    for (auto& view : views) {
      if (!view.camera.cam_from_world_true)
        return InvalidInput("--true-poses: view " + view.name + " has no true pose");
      view.camera.cam_from_world_init = *view.camera.cam_from_world_true;
    }
    options.skip_alignment = true;
  }
  M23_ASSIGN_OR_RETURN(const MergeResult result, RunMerge(coarse, views, options));
  M23_RETURN_IF_ERROR(WriteMeshPly(args.out, result.enhancement.mesh));
  if (args.json) {
    Json j = result.ToJson(views);
    j["output"] = args.out;
    PrintJson(j.dump());
  } else {
    std::cout << "enhanced mesh: " << args.out << "\n";
  }
  return Status::Ok();
}

}  // namespace

void RegisterMerge(CLI::App& app, Runner* run) {
  auto args = std::make_shared<MergeArgs>();
  CLI::App* cmd = app.add_subcommand("merge", "Align normal maps to a coarse mesh, blend them, enhance the geometry");
  cmd->add_option("--mesh", args->mesh, "coarse mesh (.ply/.obj)")->required();
  cmd->add_option("--views", args->views, "directory of views NNN/ (normals.exr, mask.png, camera.json)")->required();
  cmd->add_option("--init", args->init, "JSON of initial poses by view name (default: each camera.json's init)");
  cmd->add_option("--out", args->out, "enhanced mesh (.ply)")->required();
  cmd->add_flag("--json", args->json, "print per-view alignment, errors against true poses, timings");
  cmd->add_option("--init-rot-deg", args->options.alignment.initial_rot_deg, "expected initial rotation error")
      ->capture_default_str();
  cmd->add_option("--init-trans-frac", args->options.alignment.initial_trans_frac,
                  "expected initial translation error (fraction of the size)")
      ->capture_default_str();
  cmd->add_option("--finest-level", args->options.alignment.finest_level, "finest pyramid level aligned (0 = full)")
      ->capture_default_str();
  cmd->add_flag("--skip-alignment", args->options.skip_alignment, "use the initial poses as they are");
  cmd->add_flag("--true-poses", args->true_poses, "use the views' true poses (simulated scenes), no alignment");
  cmd->add_option("--position-weight", args->options.enhancement.position_weight, "enhancement position weight")
      ->capture_default_str();
  cmd->add_option("--normal-term", args->options.enhancement.normal_term, "enhancement normal term: face or edge")
      ->capture_default_str();
  cmd->add_option("--iterations", args->options.enhancement.max_iterations, "enhancement iterations")
      ->capture_default_str();
  cmd->add_option("--edge-weight", args->options.blending.edge_weight, "blending gradient-term weight")
      ->capture_default_str();
  cmd->callback([run, args] { *run = [args] { return RunMergeCommand(*args); }; });
}

}  // namespace m23::apps
