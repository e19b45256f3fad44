// merge23d eval: error of a mesh against the truth.
#include <iomanip>
#include <iostream>

#include "apps/command.h"
#include "core/mesh_io.h"
#include "reconstruct/evaluation.h"

namespace m23::apps {
namespace {

struct EvalArgs {
  std::string mesh, truth, heatmap;
  bool json = false;
  EvaluationOptions options;
};

Status RunEval(const EvalArgs& args) {
  M23_ASSIGN_OR_RETURN(const Mesh mesh, ReadMesh(args.mesh));
  M23_ASSIGN_OR_RETURN(const Mesh truth, ReadMesh(args.truth));
  M23_ASSIGN_OR_RETURN(const EvaluationResult result, EvaluateMesh(mesh, truth, args.options));
  if (!args.heatmap.empty()) {
    M23_ASSIGN_OR_RETURN(const std::vector<double> errors, VertexDistances(mesh, truth));
    M23_RETURN_IF_ERROR(WriteErrorHeatmap(args.heatmap, mesh, errors, 0.001 * result.radius));
  }
  if (args.json) {
    PrintJson(DumpJson(result.ToJson()));
  } else {
    std::cout << std::setprecision(4) << "mesh " << args.mesh << " against " << args.truth << " (radius "
              << result.radius << ")\n"
              << "  rms       " << result.rms_over_radius << " of the radius\n"
              << "  mean      " << result.mean_over_radius << "\n"
              << "  p95       " << result.p95_over_radius << "\n"
              << "  hausdorff " << result.hausdorff_over_radius << "\n"
              << "  normals   mean " << result.normal_mean_deg << " deg, median " << result.normal_median_deg
              << " deg\n";
    if (!args.heatmap.empty()) std::cout << "  heatmap   " << args.heatmap << "\n";
  }
  return Status::Ok();
}

}  // namespace

void RegisterEval(CLI::App& app, Runner* run) {
  auto args = std::make_shared<EvalArgs>();
  CLI::App* cmd = app.add_subcommand("eval", "Distances and normal errors of a mesh against a ground truth");
  cmd->add_option("--mesh", args->mesh, "mesh to evaluate (.ply/.obj)")->required();
  cmd->add_option("--truth", args->truth, "ground-truth mesh (.ply/.obj)")->required();
  cmd->add_flag("--json", args->json, "print one JSON object on stdout");
  cmd->add_option("--heatmap", args->heatmap, "write a PNG error heatmap (blue 0 to red 0.001 of the radius)");
  cmd->add_option("--samples", args->options.samples, "samples per surface")->capture_default_str();
  cmd->add_option("--seed", args->options.seed, "sampling seed")->check(CLI::NonNegativeNumber)->capture_default_str();
  cmd->callback([run, args] { *run = [args] { return RunEval(*args); }; });
}

}  // namespace m23::apps
