#include "bench/paper_bench.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <numeric>
#include <opencv2/core.hpp>
#include <optional>
#include <sstream>

#include "core/check.h"
#include "core/file_util.h"
#include "core/image_io.h"
#include "core/logging.h"
#include "core/raycaster.h"
#include "reconstruct/synthetic.h"

namespace m23 {
namespace fs = std::filesystem;

Status PaperBenchOptions::Check() const {
  if (scene.empty()) return InvalidInput("scene: must name armadillo, cube, bumpy, sphere or a mesh path");
  if (views < 1) return InvalidInput("views: must be at least 1");
  if (width <= 0 || height <= 0) return InvalidInput("width, height: must be > 0");
  if (!(noise_deg >= 0)) return InvalidInput("noise_deg: must be >= 0");
  if (!(init_rot_deg >= 0)) return InvalidInput("init_rot_deg: must be >= 0");
  if (!(init_trans_frac >= 0)) return InvalidInput("init_trans_frac: must be >= 0");
  if (methods.empty()) return InvalidInput("methods: at least one of ours, ours_true_poses, poisson, nehab");
  for (const auto& m : methods) {
    if (m != "ours" && m != "ours_true_poses" && m != "poisson" && m != "nehab") {
      return InvalidInput("methods: unknown method '" + m + "' (expected ours, ours_true_poses, poisson or nehab)");
    }
    if (m == "ours_true_poses" && (scene == "cube" || exact_normals)) {
      return InvalidInput("methods: ours_true_poses needs maps and poses (not the cube, not exact_normals)");
    }
    if (m == "ours_true_poses" && ours.skip_alignment) {
      return InvalidInput("methods: ours_true_poses repeats ours when ours starts at the true poses (--true-poses)");
    }
  }
  if (map_normals != "face" && map_normals != "smooth") {
    return InvalidInput("map_normals: must be face or smooth, got '" + map_normals + "'");
  }
  if (subdivide_to_vertices < 0 || subdivide_to_vertices > 20'000'000) {
    return InvalidInput("subdivide_to_vertices: must be in [0, 20000000] (0: off)");
  }
  if (subdivide_to_vertices > 0 && (scene == "cube" || exact_normals)) {
    return InvalidInput("subdivide_to_vertices: needs maps (not the cube, not exact_normals)");
  }
  M23_RETURN_IF_ERROR(ours.Check().WithContext("ours"));
  M23_RETURN_IF_ERROR(exact_ours.Check().WithContext("exact_ours"));
  M23_RETURN_IF_ERROR(poisson.Check().WithContext("poisson"));
  M23_RETURN_IF_ERROR(nehab.Check().WithContext("nehab"));
  return evaluation.Check().WithContext("evaluation");
}

double PeakRssMb() {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind("VmHWM:", 0) == 0) {
      std::istringstream in(line.substr(6));
      double kb = 0;
      in >> kb;
      return kb / 1024.0;
    }
  }
  return 0;
}

bool ResetPeakRss() {
  std::ofstream clear("/proc/self/clear_refs");
  clear << "5";
  clear.flush();
  return static_cast<bool>(clear);
}

Status SubdivideAlike(int min_vertices, Mesh* truth, Mesh* coarse) {
  if (truth->faces != coarse->faces) return InvalidInput("SubdivideAlike: the meshes must share their faces");
  while (static_cast<int>(truth->vertices.size()) < min_vertices) {
    const std::vector<std::pair<int, int>> edges = UniqueEdges(*truth);
    const size_t wanted = static_cast<size_t>(min_vertices) - truth->vertices.size();
    std::vector<bool> split(edges.size(), true);
    if (wanted < edges.size()) {
      // The longest `wanted` edges of the truth.
      std::vector<double> length(edges.size());
      for (size_t e = 0; e < edges.size(); ++e)
        length[e] = (truth->vertices[edges[e].first] - truth->vertices[edges[e].second]).norm();
      std::vector<size_t> order(edges.size());
      std::iota(order.begin(), order.end(), 0);
      std::nth_element(order.begin(), order.begin() + wanted, order.end(),
                       [&](size_t a, size_t b) { return length[a] > length[b]; });
      split.assign(edges.size(), false);
      for (size_t k = 0; k < wanted; ++k) split[order[k]] = true;
    }
    *truth = SplitEdges(*truth, edges, split);
    *coarse = SplitEdges(*coarse, edges, split);
  }
  truth->normals.clear();
  coarse->normals.clear();
  ComputeVertexNormals(truth);
  ComputeVertexNormals(coarse);
  return Status::Ok();
}

StatusOr<double> EdgeDihedralErrorDeg(const Mesh& mesh, const Mesh& truth, double offset) {
  const std::vector<Eigen::Vector3d> truth_normals = FaceNormals(truth);
  // Faces on each side of every edge of the truth.
  std::map<std::pair<int, int>, std::vector<int>> edge_faces;
  for (size_t f = 0; f < truth.faces.size(); ++f) {
    for (int k = 0; k < 3; ++k) {
      int a = truth.faces[f][k], b = truth.faces[f][(k + 1) % 3];
      edge_faces[{std::min(a, b), std::max(a, b)}].push_back(static_cast<int>(f));
    }
  }
  const double sharp_cos = std::cos(30.0 * M_PI / 180);
  std::vector<std::pair<std::pair<int, int>, std::pair<int, int>>> sharp;  // edge, faces
  std::vector<int> sharp_count(truth.vertices.size(), 0);
  for (const auto& [edge, faces] : edge_faces) {
    if (faces.size() != 2 || truth_normals[faces[0]].dot(truth_normals[faces[1]]) > sharp_cos) continue;
    sharp.push_back({edge, {faces[0], faces[1]}});
    ++sharp_count[edge.first];
    ++sharp_count[edge.second];
  }
  std::vector<Eigen::Vector3d> queries;
  std::vector<double> truth_angles;
  for (const auto& [edge, faces] : sharp) {
    if (sharp_count[edge.first] > 2 || sharp_count[edge.second] > 2) continue;
    const Eigen::Vector3d a = truth.vertices[edge.first], b = truth.vertices[edge.second];
    const Eigen::Vector3d mid = 0.5 * (a + b), dir = (b - a).normalized();
    for (int f : {faces.first, faces.second}) {
      const auto& face = truth.faces[f];
      const Eigen::Vector3d centroid =
          (truth.vertices[face[0]] + truth.vertices[face[1]] + truth.vertices[face[2]]) / 3;
      Eigen::Vector3d into = centroid - mid;
      into -= into.dot(dir) * dir;
      queries.push_back(mid + offset * into.normalized());
    }
    truth_angles.push_back(
        std::acos(std::clamp(truth_normals[faces.first].dot(truth_normals[faces.second]), -1.0, 1.0)));
  }
  if (truth_angles.empty()) return InvalidInput("edge dihedral error: the truth has no sharp edge");
  Mesh clean = mesh;
  RemoveDegenerateFaces(&clean);
  M23_ASSIGN_OR_RETURN(auto caster, RayCaster::Create(clean));
  const std::vector<Eigen::Vector3d> normals = FaceNormals(clean);
  const std::vector<ClosestPoint> closest = caster->ClosestPoints(queries);
  double sum = 0;
  for (size_t e = 0; e < truth_angles.size(); ++e) {
    const int f1 = closest[2 * e].triangle, f2 = closest[2 * e + 1].triangle;
    if (f1 < 0 || f2 < 0) return Failed("edge dihedral error: no closest point");
    const double angle = std::acos(std::clamp(normals[f1].dot(normals[f2]), -1.0, 1.0));
    sum += std::abs(angle - truth_angles[e]);
  }
  return sum / static_cast<double>(truth_angles.size()) * 180 / M_PI;
}

namespace {

// Grey headlight shading of `mesh` seen from `eye` toward the bounding-sphere centre, the whole
// object on the left and a close-up (a quarter of the field of view) on the right.
Status WriteShadedRender(const fs::path& path, const Mesh& mesh, const Eigen::Vector3d& view_direction, int size) {
  Mesh clean = mesh;
  RemoveDegenerateFaces(&clean);
  M23_ASSIGN_OR_RETURN(auto caster, RayCaster::Create(clean));
  const Sphere sphere = BoundingSphere(clean.vertices);
  cv::Mat out(size, 2 * size, CV_8UC3, cv::Scalar(255, 255, 255));
  for (int panel = 0; panel < 2; ++panel) {
    const double fov = panel == 0 ? 30.0 : 7.5;
    const CameraIntrinsics k = CameraIntrinsics::FromFieldOfView(size, size, 30.0);
    const double distance = sphere.radius / std::sin(0.9 * std::atan(0.5 * size / k.fx));
    const CameraIntrinsics kk = CameraIntrinsics::FromFieldOfView(size, size, fov);
    const Rigid3d cam_from_world =
        LookAt(sphere.center + distance * view_direction.normalized(), sphere.center, Eigen::Vector3d::UnitY());
    const RenderedView view = caster->Render(kk, cam_from_world);
    for (int y = 0; y < size; ++y) {
      for (int x = 0; x < size; ++x) {
        if (!view.mask.at<uint8_t>(y, x)) continue;
        const float s = std::abs(view.geometric_normals.at<cv::Vec3f>(y, x)[2]);
        const auto g = static_cast<uint8_t>(std::lround(255 * (0.1 + 0.85 * std::pow(s, 1.5))));
        out.at<cv::Vec3b>(y, panel * size + x) = cv::Vec3b(g, g, g);
      }
    }
  }
  return WriteImage(path, out);
}

struct MethodRun {
  std::string name;
  Mesh mesh;
  double seconds = 0;
  double peak_rss_mb = 0;
  Json details;
};

Json Round(double v) {
  return std::isfinite(v) ? Json(v) : Json(nullptr);
}

std::string HtmlTable(const Json& rows, bool dihedral) {
  std::ostringstream html;
  html << "<table border=1 cellpadding=4><tr><th>method</th><th>rms / radius</th><th>mean / radius</th>"
       << "<th>p95 / radius</th><th>normal mean (deg)</th>" << (dihedral ? "<th>edge dihedral error (deg)</th>" : "")
       << "<th>seconds</th><th>peak RSS (MB)</th></tr>\n";
  for (const auto& r : rows) {
    char buf[512];
    std::snprintf(buf, sizeof(buf), "<tr><td>%s</td><td>%.5f</td><td>%.5f</td><td>%.5f</td><td>%.2f</td>",
                  r["name"].get<std::string>().c_str(), r["rms_over_radius"].get<double>(),
                  r["mean_over_radius"].get<double>(), r["p95_over_radius"].get<double>(),
                  r["normal_mean_deg"].get<double>());
    html << buf;
    if (dihedral) {
      std::snprintf(buf, sizeof(buf), "<td>%.2f</td>", r.value("edge_dihedral_error_deg", 0.0));
      html << buf;
    }
    std::snprintf(buf, sizeof(buf), "<td>%.1f</td><td>%.0f</td></tr>\n", r.value("seconds", 0.0),
                  r.value("peak_rss_mb", 0.0));
    html << buf;
  }
  html << "</table>\n";
  return html.str();
}

}  // namespace

StatusOr<Json> RunPaperBench(const PaperBenchOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
  auto log = GetLogger("reconstruct");
  const auto bench_start = std::chrono::steady_clock::now();
  const bool cube = options.scene == "cube";
  const bool exact = cube || options.exact_normals;

  // The inputs shared by every method: the coarse mesh and the maps (or, in calibration mode,
  // the exact normals).
  SimulateOptions sim;
  sim.scene = ResolveSceneName(options.scene);
  sim.views = exact ? 1 : options.views;
  sim.width = exact ? 64 : options.width;
  sim.height = exact ? 48 : options.height;
  sim.noise_deg = options.noise_deg;
  sim.init_rot_deg = options.init_rot_deg;
  sim.init_trans_frac = options.init_trans_frac;
  sim.seed = options.seed;
  sim.level = options.level;
  sim.map_normals = options.map_normals;
  sim.tied = options.tied;
  Mesh truth, input;
  std::vector<Eigen::Vector3d> vertex_targets;     // the baselines'
  FaceTargets face_targets;                        // ours, calibration mode
  FaceTargets face_targets_from_vertices;          // ours, calibration mode, from the vertex normals
  std::map<std::string, MethodRun> pipeline_runs;  // ours and ours_true_poses, with maps
  std::vector<ViewInput> view_inputs;
  std::vector<bool> seen_vertices;  // with maps: the truth's vertices ours' first blend saw (SeenTruthVertices)
  Json input_json;
  if (cube) {
    M23_ASSIGN_OR_RETURN(truth, MakeSceneMesh(sim));
    // The cube's vertex normals: angle-weighted means of the faces around (along an edge, the
    // diagonal between its two faces; a corner's, between three).
    if (!truth.has_normals()) ComputeVertexNormals(&truth);
    input = truth;
    vertex_targets = truth.normals;
    face_targets = {FaceNormals(truth), {}};
    input_json = {
        {"targets", "truth cube's own positions, face normals (ours) and vertex normals (no maps, no alignment)"}};
  } else {
    M23_ASSIGN_OR_RETURN(SyntheticScene scene, Simulate(sim));
    truth = std::move(scene.truth);
    input = std::move(scene.coarse);
    input.normals.clear();
    ComputeVertexNormals(&input);
    if (options.subdivide_to_vertices > 0) {
      M23_RETURN_IF_ERROR(SubdivideAlike(options.subdivide_to_vertices, &truth, &input));
      log->info("bench paper: truth and coarse mesh subdivided alike to {} vertices, {} faces", input.vertices.size(),
                input.faces.size());
    }
    if (exact) {
      const bool same_faces = truth.faces == input.faces;
      if (same_faces) {
        face_targets = {FaceNormals(truth), {}};
        vertex_targets = truth.normals;
      } else {
        M23_ASSIGN_OR_RETURN(vertex_targets, TransferVertexNormals(truth, truth.normals, input));
        face_targets = FaceTargetsFromVertexNormals(input, vertex_targets);
      }
      input_json = {{"targets", same_faces ? "the truth's exact face and vertex normals on the coarse mesh, which "
                                             "shares the truth's faces (no maps, no alignment)"
                                           : "the truth's normal at each coarse vertex's closest point"}};
    } else {
      view_inputs = ToViewInputs(scene);
      // Without alignment (isolating the geometry step) every method gets the true poses.
      if (options.ours.skip_alignment) M23_RETURN_IF_ERROR(StartFromTruePoses(&view_inputs));
      // The pipeline on the coarse mesh as method `name`: timed, with its own peak memory.
      auto run_pipeline = [&](const std::string& name, const std::vector<ViewInput>& views,
                              const MergeOptions& merge) -> StatusOr<MergeResult> {
        const bool reset = ResetPeakRss();
        const auto start = std::chrono::steady_clock::now();
        M23_ASSIGN_OR_RETURN(MergeResult r, RunMergePipeline(input, views, merge));
        MethodRun run;
        run.name = name;
        run.mesh = r.mesh;
        run.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        run.peak_rss_mb = PeakRssMb();
        run.details = r.ToJson(view_inputs);
        if (!reset) run.details["peak_rss_note"] = "could not reset the peak: process peak so far";
        pipeline_runs[name] = std::move(run);
        return r;
      };
      // Ours first: its first blend is the baselines' input.
      MergeOptions ours = options.ours;
      ours.alignment.tied = ours.alignment.tied || options.tied;
      M23_ASSIGN_OR_RETURN(MergeResult r, run_pipeline("ours", view_inputs, ours));
      if (std::find(options.methods.begin(), options.methods.end(), "ours_true_poses") != options.methods.end()) {
        // The same pipeline on the same coarse mesh from the true poses, not aligned: what the
        // alignment costs the result.
        std::vector<ViewInput> at_truth = view_inputs;
        M23_RETURN_IF_ERROR(StartFromTruePoses(&at_truth));
        MergeOptions fixed = ours;
        fixed.skip_alignment = true;
        fixed.passes = static_cast<int>(r.passes.size());  // as many as ours ran, so only the poses differ
        M23_RETURN_IF_ERROR(run_pipeline("ours_true_poses", at_truth, fixed).status());
        Json& details = pipeline_runs["ours_true_poses"].details;
        if (!details.contains("peak_rss_note"))
          details["peak_rss_note"] = "measured while ours' result was held: not comparable with ours' peak";
      }
      vertex_targets = r.first_blend.normals;
      if (r.first_mesh.vertices.size() != input.vertices.size()) input = r.first_mesh;  // subdivided
      M23_ASSIGN_OR_RETURN(seen_vertices, SeenTruthVertices(truth, input, r.first_blend.views_per_face));
      input_json = {{"targets", "aligned and blended normal maps"},
                    {"map_normals", options.map_normals},
                    {"views", r.alignment.ToJson(view_inputs)},
                    {"first_blend", r.first_blend.ToJson()},
                    {"align_seconds", r.align_seconds}};
    }
  }
  if (exact) face_targets_from_vertices = FaceTargetsFromVertexNormals(input, vertex_targets);
  const Sphere sphere = BoundingSphere(truth.vertices);
  input_json["vertices"] = input.vertices.size();
  input_json["faces"] = input.faces.size();
  input_json["mean_edge_length_over_radius"] = MeanEdgeLength(input) / sphere.radius;

  std::vector<MethodRun> runs;
  for (const std::string& name : options.methods) {
    if (auto it = pipeline_runs.find(name); it != pipeline_runs.end()) {
      runs.push_back(std::move(it->second));
      continue;
    }
    M23_CHECK(name != "ours_true_poses");  // Check() leaves it only with maps, where it ran above
    // Calibration mode runs ours twice: exact face normals, and targets from exact vertex normals.
    const std::vector<std::string> variants =
        name == "ours" ? std::vector<std::string>{"ours", "ours_vertex_targets"} : std::vector<std::string>{name};
    for (const std::string& variant : variants) {
      MethodRun run;
      run.name = variant;
      const bool reset = ResetPeakRss();
      const auto start = std::chrono::steady_clock::now();
      if (name == "ours") {
        // Exact face normals are tied to their faces: the calibration settings. Targets made from
        // vertex normals are not consistent with any surface (as maps are not): the pipeline's.
        const bool faces = variant == "ours";
        const EnhancementOptions& enhancement = faces ? options.exact_ours : options.ours.enhancement;
        M23_ASSIGN_OR_RETURN(EnhancementResult r,
                             EnhanceGeometry(input, faces ? face_targets : face_targets_from_vertices, enhancement));
        run.mesh = std::move(r.mesh);
        run.details = r.ToJson();
        run.details["options"] = OptionFieldsToJson(enhancement);
      } else if (name == "poisson") {
        M23_ASSIGN_OR_RETURN(PoissonResult r, IteratedPoisson(input, vertex_targets, options.poisson));
        run.details = r.ToJson();
        run.mesh = std::move(r.mesh);
      } else {
        M23_ASSIGN_OR_RETURN(NehabResult r, IteratedNehab(input, vertex_targets, {}, options.nehab));
        run.details = r.ToJson();
        run.mesh = std::move(r.mesh);
      }
      run.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      run.peak_rss_mb = PeakRssMb();
      if (!reset) run.details["peak_rss_note"] = "could not reset the peak: process peak so far";
      log->info("bench paper: {} done in {:.1f} s", variant, run.seconds);
      runs.push_back(std::move(run));
    }
  }

  // Evaluation against the truth.
  const double edge_length = MeanEdgeLength(truth);
  auto evaluate = [&](const std::string& name, const Mesh& mesh) -> StatusOr<Json> {
    M23_ASSIGN_OR_RETURN(EvaluationResult e, EvaluateMesh(mesh, truth, options.evaluation));
    Json j = {{"name", name},
              {"rms_over_radius", e.rms_over_radius},
              {"mean_over_radius", e.mean_over_radius},
              {"p95_over_radius", e.p95_over_radius},
              {"hausdorff_over_radius", e.hausdorff_over_radius},
              {"normal_mean_deg", e.normal_mean_deg},
              {"normal_median_deg", e.normal_median_deg}};
    if (!seen_vertices.empty()) {
      // Where the error is: in what the maps saw (ours' first blend) or beside it.
      M23_ASSIGN_OR_RETURN(const SeenSplit split, SplitErrorBySeen(mesh, truth, seen_vertices));
      j["seen_split"] = split.ToJson();
    }
    if (cube) {
      // Headline at 1.5 edge lengths (the second ring of faces); the profile also gives 0.5 (inside
      // the faces along the edge, whose corner normals on the edge are the diagonal every method
      // receives, so every method bevels them) and 3.
      Json profile = Json::object();
      for (double edges : {0.5, 1.5, 3.0}) {
        M23_ASSIGN_OR_RETURN(double d, EdgeDihedralErrorDeg(mesh, truth, edges * edge_length));
        profile[fmt::format("{:.1f}", edges)] = d;
        if (edges == 1.5) j["edge_dihedral_error_deg"] = d;
      }
      j["edge_dihedral_error_profile_deg"] = profile;
    }
    return j;
  };
  M23_ASSIGN_OR_RETURN(Json coarse_json, evaluate("input", input));
  Json methods = Json::array();
  std::map<std::string, double> rms, normal_mean;
  for (const MethodRun& run : runs) {
    M23_ASSIGN_OR_RETURN(Json j, evaluate(run.name, run.mesh));
    j["seconds"] = run.seconds;
    j["peak_rss_mb"] = run.peak_rss_mb;
    j["details"] = run.details;
    rms[run.name] = j["rms_over_radius"].get<double>();
    normal_mean[run.name] = j["normal_mean_deg"].get<double>();
    methods.push_back(j);
  }
  Json ratios = Json::object();
  if (rms.count("ours") && rms.count("poisson")) ratios["ours_over_poisson_rms"] = Round(rms["ours"] / rms["poisson"]);
  if (rms.count("ours") && rms.count("nehab")) ratios["ours_over_nehab_rms"] = Round(rms["ours"] / rms["nehab"]);
  if (rms.count("ours") && rms.count("ours_true_poses")) {
    // Issue 15's measure of what the alignment costs: both results as fractions of the coarse
    // mesh's rms, and the first minus the second.
    const double coarse_rms = coarse_json["rms_over_radius"].get<double>();
    ratios["ours_over_coarse_rms"] = Round(rms["ours"] / coarse_rms);
    ratios["ours_true_poses_over_coarse_rms"] = Round(rms["ours_true_poses"] / coarse_rms);
    ratios["alignment_cost_of_coarse_rms"] = Round((rms["ours"] - rms["ours_true_poses"]) / coarse_rms);
    ratios["alignment_cost_normal_mean_deg"] = Round(normal_mean["ours"] - normal_mean["ours_true_poses"]);
  }

  Json out = {{"scene", options.scene},
              {"scene_source", sim.scene},
              {"views", exact ? 0 : options.views},
              {"seed", options.seed},
              {"exact_normals", exact},
              {"tied", options.tied},
              {"radius", sphere.radius},
              {"input", input_json},
              {"coarse", coarse_json},
              {"methods", methods},
              {"ratios", ratios},
              {"ours_options", exact ? OptionFieldsToJson(options.exact_ours) : options.ours.ToJson()}};

  if (!options.report_dir.empty()) {
    const fs::path dir = options.report_dir;
    M23_RETURN_IF_ERROR(EnsureDirectory(dir));
    const Eigen::Vector3d view_direction = cube ? Eigen::Vector3d(0.6, 0.5, 1.0) : Eigen::Vector3d::UnitZ();
    std::vector<std::pair<std::string, const Mesh*>> meshes = {{"input", &input}, {"truth", &truth}};
    for (const MethodRun& run : runs) meshes.push_back({run.name, &run.mesh});
    std::ostringstream html;
    html << "<!doctype html><html><head><meta charset=utf-8><title>merge23d bench paper: " << options.scene
         << "</title></head><body>\n<h1>Merge2-3D comparison: " << options.scene
         << "</h1>\n<p>Input: " << input_json["targets"].get<std::string>() << "; " << input.vertices.size()
         << " vertices. Errors are "
         << "fractions of the truth's bounding-sphere radius; heatmaps run from blue at 0 to red at 0.001 of it."
         << "</p>\n";
    Json rows = Json::array({coarse_json});
    for (const auto& m : methods) rows.push_back(m);
    html << HtmlTable(rows, cube);
    for (const auto& [name, mesh] : meshes) {
      html << "<h2>" << name << "</h2>\n";
      if (name != "truth") {
        M23_ASSIGN_OR_RETURN(std::vector<double> errors, VertexDistances(*mesh, truth));
        Mesh clean = *mesh;
        M23_RETURN_IF_ERROR(WriteErrorHeatmap(dir / (name + "_heatmap.png"), clean, errors, 0.001 * sphere.radius));
        html << "<img src='" << name << "_heatmap.png' width=400>\n";
      }
      M23_RETURN_IF_ERROR(WriteShadedRender(dir / (name + "_shaded.png"), *mesh, view_direction, 600));
      html << "<img src='" << name << "_shaded.png' width=800>\n";
    }
    html << "<h2>JSON</h2><pre>" << DumpJson(out, 2) << "</pre></body></html>\n";
    M23_RETURN_IF_ERROR(WriteFileAtomic(dir / "index.html", html.str()));
  }
  out["total_seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - bench_start).count();
  return out;
}

}  // namespace m23
