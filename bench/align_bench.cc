#include "bench/align_bench.h"

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <utility>

#include "bench/render_bench.h"
#include "core/logging.h"
#include "reconstruct/merge.h"
#include "reconstruct/synthetic.h"

namespace m23::bench {

Status AlignBenchOptions::Check() const {
  M23_RETURN_IF_ERROR(CheckOptionFields(*this));
  return alignment.Check();
}

namespace {

// An alignment's evaluations and rays: tied views share one count (each view carries it), others
// add up.
std::pair<int, int64_t> Totals(const ViewsAlignment& aligned) {
  if (aligned.tied) return {aligned.alignments.front().evaluations, aligned.alignments.front().rays};
  std::pair<int, int64_t> sum{0, 0};
  for (const AlignmentResult& a : aligned.alignments) {
    sum.first += a.evaluations;
    sum.second += a.rays;
  }
  return sum;
}

}  // namespace

StatusOr<Json> RunAlignBench(const AlignBenchOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
  auto log = GetLogger("bench");
  SimulateOptions simulate;
  simulate.scene = ResolveSceneName(options.scene);
  simulate.views = options.views;
  simulate.width = options.width;
  simulate.height = options.height;
  const AlignmentOptions& alignment = options.alignment;
  simulate.init_rot_deg = options.from_truth ? 0.0 : alignment.initial_rot_deg;
  simulate.init_trans_frac = options.from_truth ? 0.0 : alignment.initial_trans_frac;
  simulate.tied = alignment.tied;

  Json seeds = Json::array();
  int converged_seeds = 0;
  Mesh first_coarse;  // seed 1's, for the raw Embree figures
  CameraIntrinsics first_camera;
  std::vector<Rigid3d> first_poses;
  for (int seed = 1; seed <= options.seeds; ++seed) {
    simulate.seed = static_cast<uint64_t>(seed);
    M23_ASSIGN_OR_RETURN(const SyntheticScene scene, Simulate(simulate));
    if (seed == 1) {
      first_coarse = scene.coarse;
      first_camera = scene.views.front().intrinsics;
      for (const SyntheticView& v : scene.views) first_poses.push_back(v.cam_from_world_true);
    }
    const auto start = std::chrono::steady_clock::now();
    const std::vector<ViewInput> inputs = ToViewInputs(scene);
    MergeOptions merge;
    merge.alignment = alignment;
    merge.passes = options.passes;
    merge.refine_targets = options.refine_targets;
    ViewsAlignment aligned;
    if (options.passes == 1) {
      M23_ASSIGN_OR_RETURN(auto caster, RayCaster::Create(scene.coarse));
      M23_ASSIGN_OR_RETURN(aligned, AlignViews(*caster, inputs, alignment));
    } else {
      M23_ASSIGN_OR_RETURN(const MergeResult merged, RunMergePipeline(scene.coarse, inputs, merge));
      aligned = merged.alignment;
    }
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    const auto [evaluations, rays] = Totals(aligned);
    Json reference = nullptr;
    if (options.reference && options.passes == 1) {
      // The reference: the alignment as issue 15 found it (every output of the full render, every
      // pixel, one ray at a time, every pixel scored, Nelder-Mead to its fixed 1e-7).
      AlignmentOptions full = alignment;
      full.lean_render = false;
      full.pose_tolerance_deg = 0;
      full.bounded_render = false;
      full.fine_pixel_step = 1;
      full.packet_rays = false;
      const auto ref_start = std::chrono::steady_clock::now();
      M23_ASSIGN_OR_RETURN(auto caster, RayCaster::Create(scene.coarse));
      M23_ASSIGN_OR_RETURN(const ViewsAlignment ref, AlignViews(*caster, inputs, full));
      const double ref_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - ref_start).count();
      // ViewsAlignment::Worst, against the truth's bounding sphere as below.
      ViewsAlignment ref_against_truth = ref;
      for (size_t i = 0; i < inputs.size(); ++i)
        ref_against_truth.pose_errors[i] =
            ComparePoses(ref.alignments[i].cam_from_world, scene.views[i].cam_from_world_true, scene.bounding_sphere);
      const PoseError ref_worst = ref_against_truth.Worst();
      const int64_t ref_rays = Totals(ref).second;
      reference = {{"seconds", ref_seconds},
                   {"seconds_per_view", ref_seconds / static_cast<double>(inputs.size())},
                   {"rays_per_second", static_cast<double>(ref_rays) / ref_seconds},
                   {"speedup", ref_seconds / seconds},
                   {"worst_rotation_error_deg", ref_worst.rotation_deg},
                   {"worst_translation_error_frac", ref_worst.translation_frac}};
      log->info(
          "seed {}: reference (the full render of every pixel, one ray at a time) {:.1f} s, worst view {:.3f} deg, "
          "{:.5f}; "
          "these settings {:.1f} s: {:.2f}x faster",
          seed, ref_seconds, ref_worst.rotation_deg, ref_worst.translation_frac, seconds, ref_seconds / seconds);
    }
    double worst_rot = 0, worst_trans = 0;
    Json views = Json::array();
    for (size_t i = 0; i < inputs.size(); ++i) {
      // Against the truth's bounding sphere (AlignViews reports against the mesh's).
      const PoseError error =
          ComparePoses(aligned.alignments[i].cam_from_world, scene.views[i].cam_from_world_true, scene.bounding_sphere);
      views.push_back({{"rotation_error_deg", error.rotation_deg},
                       {"usable", aligned.alignments[i].usable},
                       {"translation_error_frac", error.translation_frac},
                       {"evaluations", aligned.alignments[i].evaluations}});
      worst_rot = std::max(worst_rot, error.rotation_deg);
      worst_trans = std::max(worst_trans, error.translation_frac);
    }
    const bool converged = worst_rot < options.max_rot_deg && worst_trans < options.max_trans_frac;
    converged_seeds += converged;
    log->info("seed {}: worst view {:.3f} deg, {:.5f} of the size{} ({:.0f} s)", seed, worst_rot, worst_trans,
              converged ? ", converged" : "", seconds);
    seeds.push_back({{"seed", seed},
                     {"worst_rotation_error_deg", worst_rot},
                     {"worst_translation_error_frac", worst_trans},
                     {"converged", converged},
                     {"views", views},
                     {"seconds", seconds},
                     {"seconds_per_view", seconds / static_cast<double>(inputs.size())},
                     // With passes > 1 the time is the whole merge pipeline's and the counts the last pass's.
                     {"evaluations_per_second", options.passes == 1 ? Json(evaluations / seconds) : Json()},
                     {"rays", rays},
                     {"rays_per_second", options.passes == 1 ? Json(static_cast<double>(rays) / seconds) : Json()},
                     {"reference", reference}});
  }
  // Beside the alignment's rays per second: Embree alone on the same coarse mesh (seed 1's), at
  // the finest level's size, from the true poses, as `bench render` measures it.
  Json raw = nullptr;
  {
    CameraIntrinsics k = first_camera;
    for (int level = 0; level < alignment.finest_level && k.width / 2 >= alignment.coarsest_width; ++level) {
      k = k.Scaled(0.5);
    }
    M23_ASSIGN_OR_RETURN(const RawEmbreeRates rates, RawEmbreeRaysPerSecond(first_coarse, k, first_poses, 20));
    raw = {{"resolution", std::to_string(k.width) + "x" + std::to_string(k.height)},
           {"rays_per_second_one_at_a_time", rates.one_at_a_time},
           {"rays_per_second_in_packets", rates.in_packets}};
    log->info("Embree alone on the coarse mesh at {}x{}: {:.3g} rays/s one at a time, {:.3g} in packets of 8", k.width,
              k.height, rates.one_at_a_time, rates.in_packets);
  }
  return Json{
      {"benchmark", "align"},
      {"raw_embree", raw},
      {"scene", options.scene},
      {"views", options.views},
      {"from_truth", options.from_truth},
      {"tied", alignment.tied},
      {"bounded_render", alignment.bounded_render},
      {"fine_pixel_step", alignment.fine_pixel_step},
      {"passes", options.passes},
      {"alignment", OptionFieldsToJson(alignment)},
      {"criterion", {{"max_rotation_deg", options.max_rot_deg}, {"max_translation_frac", options.max_trans_frac}}},
      {"seeds", seeds},
      {"converged_seeds", converged_seeds},
      {"total_seeds", options.seeds}};
}

}  // namespace m23::bench
