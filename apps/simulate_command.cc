// merge23d simulate: a synthetic scene with ground truth.
#include <iostream>

#include "apps/command.h"
#include "core/config.h"
#include "core/file_util.h"
#include "core/logging.h"
#include "reconstruct/synthetic.h"

namespace m23::apps {
namespace {

struct SimulateArgs {
  SimulateOptions options;
  std::string config;
  std::string resolution;
  std::string out;
};

Status RunSimulate(SimulateArgs& args, CLI::App* cmd) {
  SimulateOptions options;  // defaults, then the config file, then the flags given
  if (!args.config.empty()) {
    M23_ASSIGN_OR_RETURN(auto doc, ConfigDocument::FromFile(args.config));
    options.ReadConfig(doc->Root().Section("simulate"));
    M23_RETURN_IF_ERROR(doc->Finish());
  }
  auto given = [&](const char* flag) { return cmd->count(flag) > 0; };
  if (given("--scene")) options.scene = args.options.scene;
  if (given("--views")) options.views = args.options.views;
  if (given("--noise-deg")) options.noise_deg = args.options.noise_deg;
  if (given("--init-rot-deg")) options.init_rot_deg = args.options.init_rot_deg;
  if (given("--init-trans-frac")) options.init_trans_frac = args.options.init_trans_frac;
  if (given("--seed")) options.seed = args.options.seed;
  if (given("--smooth")) options.smooth = args.options.smooth;
  if (given("--fov-deg")) options.fov_x_deg = args.options.fov_x_deg;
  if (given("--level")) options.level = args.options.level;
  if (given("--map-normals")) options.map_normals = args.options.map_normals;
  if (given("--resolution")) {
    int w = 0, h = 0;
    char x = 0, extra = 0;
    if (std::sscanf(args.resolution.c_str(), "%d%c%d%c", &w, &x, &h, &extra) != 3 || (x != 'x' && x != 'X')) {
      return InvalidInput("--resolution: expected WIDTHxHEIGHT (e.g. 1024x768), got '" + args.resolution + "'");
    }
    options.width = w;
    options.height = h;
  }
  M23_RETURN_IF_ERROR(options.Check().WithContext(args.config.empty() ? "simulate" : args.config));
  M23_ASSIGN_OR_RETURN(const SyntheticScene scene, Simulate(options));
  // Staged: a failed or killed run leaves the folder as it was, and a scene with fewer views
  // replaces views/ whole instead of mixing with an older scene's views.
  M23_ASSIGN_OR_RETURN(StagedOutputDir staged, StagedOutputDir::Make(args.out, StagedOutputDir::Mode::kReplaceEntries));
  M23_RETURN_IF_ERROR(WriteSyntheticScene(scene, options, staged.path()));
  M23_RETURN_IF_ERROR(staged.Commit());
  auto log = GetLogger("merge23d");
  log->info("wrote {}/truth.ply, {}/coarse.ply and {} views under {}/views", args.out, args.out, scene.views.size(),
            args.out);
  std::cout << "truth:  " << args.out << "/truth.ply\n"
            << "coarse: " << args.out << "/coarse.ply\n"
            << "views:  " << args.out << "/views/000 .. " << scene.views.size() - 1 << "\n";
  return Status::Ok();
}

}  // namespace

void RegisterSimulate(CLI::App& app, Runner* run) {
  auto args = std::make_shared<SimulateArgs>();
  CLI::App* cmd = app.add_subcommand("simulate", "Simulate a scene: truth and coarse meshes, normal maps, cameras");
  const SimulateOptions d;
  cmd->add_option("--scene", args->options.scene, "cube, sphere, bumpy, vase, or a .ply/.obj mesh file")
      ->default_str(d.scene);
  cmd->add_option("--views", args->options.views, "number of views")->default_str(std::to_string(d.views));
  cmd->add_option("--resolution", args->resolution, "normal-map size WIDTHxHEIGHT")
      ->default_str(std::to_string(d.width) + "x" + std::to_string(d.height));
  cmd->add_option("--noise-deg", args->options.noise_deg, "normal noise, degrees per tangent axis")
      ->default_str(std::to_string(d.noise_deg));
  cmd->add_option("--init-rot-deg", args->options.init_rot_deg, "initial pose rotation error, degrees")
      ->default_str("0");
  cmd->add_option("--init-trans-frac", args->options.init_trans_frac,
                  "initial pose translation error, fraction of the object size")
      ->default_str("0");
  cmd->add_option("--seed", args->options.seed, "random seed (same seed, same bytes)")
      ->check(CLI::NonNegativeNumber)
      ->default_str("1");
  cmd->add_option("--smooth", args->options.smooth, "coarse-mesh smoothing: corrected or plain")->default_str(d.smooth);
  cmd->add_option("--fov-deg", args->options.fov_x_deg, "horizontal field of view, degrees")->default_str("40");
  cmd->add_option("--level", args->options.level, "subdivision level of procedural scenes")->default_str("6");
  cmd->add_flag("--tied", args->options.tied,
                "views tied by a rig: one initial object-pose error shared by all views, camera.json says tied");
  cmd->add_option("--map-normals", args->options.map_normals,
                  "normals in the maps: face (the truth's faces) or smooth (interpolated)")
      ->default_str(d.map_normals);
  cmd->add_option("--config", args->config, "TOML file with a [simulate] table (flags override it)");
  cmd->add_option("--out", args->out, "output directory")->required();
  cmd->callback([run, args, cmd] { *run = [args, cmd] { return RunSimulate(*args, cmd); }; });
}

}  // namespace m23::apps
