// merge23d bench: benchmarks with a reference in the same run.
#include <iostream>

#include "apps/command.h"
#include "apps/option_flags.h"
#include "bench/align_bench.h"
#include "bench/render_bench.h"
#ifdef M23_HAVE_LIGHT_SIM
#include "bench/soak_bench.h"
#endif
#include "bench/paper_bench.h"
#include "bench/ps_bench.h"
#include "core/config.h"

namespace m23::apps {

void RegisterBench(CLI::App& app, Runner* run) {
  CLI::App* bench = app.add_subcommand("bench", "Benchmarks (each prints a ratio against a reference run)");
  bench->require_subcommand(1);

  auto render = std::make_shared<bench::RenderBenchOptions>();
  auto resolution = std::make_shared<std::string>();
  CLI::App* cmd = bench->add_subcommand("render", "Ray-cast renderer: rays per second on a ~100k-triangle mesh");
  cmd->add_option("--mesh", render->mesh, "mesh (default: shared armadillo, else procedural)");
  cmd->add_option("--resolution", *resolution, "image size WIDTHxHEIGHT (default 1024x1024)");
  cmd->add_option("--repeats", render->repeats, "renders to time")->capture_default_str();
  cmd->callback([run, render, resolution] {
    *run = [render, resolution]() -> Status {
      if (!resolution->empty() && std::sscanf(resolution->c_str(), "%dx%d", &render->width, &render->height) != 2) {
        return InvalidInput("--resolution: expected WIDTHxHEIGHT, got '" + *resolution + "'");
      }
      M23_ASSIGN_OR_RETURN(const Json result, bench::RunRenderBench(*render));
      PrintJson(DumpJson(result));
      return Status::Ok();
    };
  });

  auto align = std::make_shared<bench::AlignBenchOptions>();
  CLI::App* align_cmd = bench->add_subcommand(
      "align", "Alignment over many seeds: how many converge below 0.1 degree and 0.001 of the size");
  AddOptionFlags(align_cmd, align.get(), "");
  AddOptionFlags(align_cmd, &align->alignment, "");
  align_cmd->callback([run, align] {
    *run = [align]() -> Status {
      M23_ASSIGN_OR_RETURN(const Json result, bench::RunAlignBench(*align));
      PrintJson(DumpJson(result));
      return Status::Ok();
    };
  });

  auto paper = std::make_shared<PaperBenchOptions>();
  auto paper_json = std::make_shared<bool>(false);
  auto paper_config = std::make_shared<std::string>();
  CLI::App* paper_cmd = bench->add_subcommand(
      "paper",
      "The paper's comparison: ours, iterated screened Poisson and iterated Nehab et al. 2005 on the same "
      "aligned and blended normals");
  paper_cmd->add_option("--scene", paper->scene, "armadillo (shared data), cube, bumpy, or a mesh path")
      ->capture_default_str();
  paper_cmd->add_option("--views", paper->views, "views")->capture_default_str();
  paper_cmd->add_option("--seed", paper->seed, "seed")->check(CLI::NonNegativeNumber)->capture_default_str();
  paper_cmd->add_option("--report", paper->report_dir, "write index.html, heatmaps and renders here");
  paper_cmd->add_flag("--exact-normals", paper->exact_normals,
                      "calibration: the truth's exact face normals (ours) and vertex normals (all), no maps");
  paper_cmd->add_option("--map-normals", paper->map_normals, "normals drawn into the maps: face or smooth")
      ->capture_default_str();
  paper_cmd->add_option("--noise-deg", paper->noise_deg, "map noise, degrees per tangent axis")->capture_default_str();
  CLI::Option* config = paper_cmd->add_option(
      "--config", *paper_config,
      "TOML with [align], [blend], [enhance], [snap], [merge] tables for ours (as process reads)");
  paper_cmd->add_option("--passes", paper->ours.passes, "ours: passes (alignment, then blend-enhance steps)")
      ->capture_default_str()
      ->excludes(config);
  paper_cmd->add_option("--iterations", paper->ours.enhancement.iterations, "ours: blend-enhance steps per pass")
      ->capture_default_str()
      ->excludes(config);
  paper_cmd->add_flag("!--no-snap", paper->ours.snapping.enabled, "ours: no snapping")->excludes(config);
  paper_cmd->add_flag("--true-poses", paper->ours.skip_alignment,
                      "ours and the baselines at the true poses (no alignment): isolates the geometry step");
  paper_cmd->add_flag("--tied", paper->tied, "a rig's views: one initial object-pose error for all, aligned jointly");
  paper_cmd
      ->add_option("--subdivide-to", paper->subdivide_to_vertices,
                   "scale mode: truth and coarse mesh subdivided alike to at least this many vertices")
      ->capture_default_str();
  paper_cmd->add_option("--width", paper->width, "map width, pixels")->capture_default_str();
  paper_cmd->add_option("--height", paper->height, "map height, pixels")->capture_default_str();
  paper_cmd
      ->add_option("--methods", paper->methods,
                   "methods, in order: ours, ours_true_poses (ours from the true poses, not aligned), poisson, nehab")
      ->capture_default_str();
  paper_cmd->add_flag("--json", *paper_json, "print the JSON on one line (default: indented)");
  paper_cmd->callback([run, paper, paper_json, paper_config] {
    *run = [paper, paper_json, paper_config]() -> Status {
      if (!paper_config->empty()) {
        M23_ASSIGN_OR_RETURN(auto doc, ConfigDocument::FromFile(*paper_config));
        paper->ours.ReadConfig(doc->Root());
        M23_RETURN_IF_ERROR(doc->Finish());
      }
      M23_ASSIGN_OR_RETURN(const Json result, RunPaperBench(*paper));
      PrintJson(*paper_json ? DumpJson(result) : DumpJson(result, 2));
      return Status::Ok();
    };
  });

  auto ps = std::make_shared<PsBenchOptions>();
  CLI::App* ps_cmd = bench->add_subcommand(
      "ps",
      "Photometric stereo against a numpy-like batched reference in the same run, thread scaling, the 24 MP x 32 "
      "lights solve (time, peak memory), and end to end from 16-bit PNG files against decoding them alone");
  ps_cmd->add_option("--width", ps->width, "full-size width")->capture_default_str();
  ps_cmd->add_option("--height", ps->height, "full-size height")->capture_default_str();
  ps_cmd->add_option("--reference-width", ps->reference_width, "width of the comparison with the reference")
      ->capture_default_str();
  ps_cmd->add_option("--reference-height", ps->reference_height, "height of the comparison with the reference")
      ->capture_default_str();
  ps_cmd->add_option("--lights", ps->lights, "lights")->capture_default_str();
  ps_cmd->add_option("--method", ps->method, "solver of the full-size and files runs: robust or l2")
      ->capture_default_str();
  ps_cmd->add_option("--threads", ps->threads, "threads of the multi-threaded runs (0: all cores)")
      ->capture_default_str();
  ps_cmd->add_option("--tile-rows", ps->tile_rows, "rows a band")->capture_default_str();
  ps_cmd->add_option("--repeats", ps->repeats, "repeats of each run at the reference size (the fastest counts)")
      ->capture_default_str();
  ps_cmd->add_option("--scratch", ps->scratch_dir,
                     "folder of the files run's images and scratch file (about 8 GB at 24 MP x 32; default: the "
                     "temporary folder)");
  ps_cmd->add_flag("!--no-full-size", ps->full_size, "skip the full-size solve");
  ps_cmd->add_flag("!--no-files", ps->files, "skip the end-to-end run from files");
  ps_cmd->callback([run, ps] {
    *run = [ps]() -> Status {
      M23_ASSIGN_OR_RETURN(const Json result, RunPhotometricBench(*ps));
      PrintJson(DumpJson(result));
      return Status::Ok();
    };
  });

#ifdef M23_HAVE_LIGHT_SIM
  auto soak = std::make_shared<bench::SoakBenchOptions>();
  CLI::App* soak_cmd = bench->add_subcommand(
      "soak", "Faulted capture soak: the real firmware in simavr and a fake camera, counting lost frames");
  soak_cmd->add_option("--views", soak->views, "views (exposures: views x (lights + 1))")->capture_default_str();
  soak_cmd->add_option("--lights", soak->lights, "LEDs per view")->capture_default_str();
  soak_cmd->add_option("--busy", soak->busy, "probability per exposure of a busy camera")->capture_default_str();
  soak_cmd->add_option("--timeout", soak->timeout, "... of a camera timeout")->capture_default_str();
  soak_cmd->add_option("--corrupt", soak->corrupt, "... of a corrupt download")->capture_default_str();
  soak_cmd->add_option("--disconnect", soak->disconnect, "... of a camera disconnect (the session is resumed)")
      ->capture_default_str();
  soak_cmd->add_option("--controller-reset", soak->controller_reset, "... of a controller reset mid-exposure")
      ->capture_default_str();
  soak_cmd->add_option("--line-flip", soak->line_flip, "serial noise: probability of a flipped bit per byte")
      ->capture_default_str();
  soak_cmd->add_option("--line-drop", soak->line_drop, "serial noise: probability of a lost byte")
      ->capture_default_str();
  soak_cmd->add_option("--seed", soak->seed, "seed of the faults and the noise")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  soak_cmd->add_option("--work", soak->work, "keep the session here (default: a temporary folder, removed)");
  soak_cmd->callback([run, soak] {
    *run = [soak]() -> Status {
      M23_ASSIGN_OR_RETURN(const Json result, bench::RunSoakBench(*soak));
      PrintJson(DumpJson(result));
      const bool clean =
          result["lost"] == 0 && result["duplicated"] == 0 && result["wrong_light"] == 0 && result["complete"] == true;
      return clean ? Status::Ok() : Failed("soak: frames lost, duplicated or wrong (see the JSON)");
    };
  });
#endif
}

}  // namespace m23::apps
