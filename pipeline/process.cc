#include "pipeline/process.h"

#include <signal.h>
#include <unistd.h>

#include <cmath>
#include <map>
#include <opencv2/imgproc.hpp>
#include <optional>

#include "capture/rig_config.h"
#include "capture/session/session.h"
#include "capture/session_calibration.h"
#include "core/config.h"
#include "core/file_util.h"
#include "core/hash.h"
#include "core/image_io.h"
#include "core/logging.h"
#include "core/mesh_io.h"
#include "core/mesh_smoothing.h"
#include "core/raycaster.h"
#include "core/time.h"
#include "image/decode.h"
#include "image/row_decode.h"
#include "pipeline/internal/report.h"
#include "reconstruct/evaluation.h"
#include "reconstruct/merge.h"
#include "reconstruct/photometric/photometric_stereo.h"

#ifndef M23_VERSION
#define M23_VERSION "unknown"
#endif

namespace m23 {

namespace fs = std::filesystem;

namespace {

Eigen::Vector3d Vec3(const Json& j) {
  return {j.at(0).get<double>(), j.at(1).get<double>(), j.at(2).get<double>()};
}

// What the ps step needs of a view's calib/spheres.json: each sphere's disc in the image, and the
// mirror's and matte sphere's centres in the camera frame when calibrated. A malformed file is
// InvalidInput naming it (nlohmann's exceptions never leave).
struct CalibratedSpheres {
  std::vector<std::pair<Eigen::Vector2d, double>> discs;
  std::optional<Eigen::Vector3d> mirror, matte;
};

StatusOr<CalibratedSpheres> ReadCalibratedSpheres(const fs::path& path) {
  M23_ASSIGN_OR_RETURN(const Json json, ReadJsonFile(path));
  CalibratedSpheres out;
  try {
    for (const Json& s : json.at("spheres")) {
      out.discs.push_back({{s.at("center_px").at(0).get<double>(), s.at("center_px").at(1).get<double>()},
                           s.at("radius_px").get<double>()});
      if (!s.contains("center_in_cam")) continue;
      (s.at("kind").get<std::string>() == "mirror" ? out.mirror : out.matte) = Vec3(s.at("center_in_cam"));
    }
  } catch (const Json::exception& e) {
    return InvalidInput(path.string() + ": not a spheres file of ours (" + e.what() +
                        "); expected {\"spheres\": [{\"kind\", \"center_px\": [x, y], \"radius_px\", "
                        "\"center_in_cam\": [x, y, z]}]}");
  }
  return out;
}

// `[ps]` knobs of the ps step beyond PsOptions'.
struct PsStepOptions {
  double object_albedo_fraction = 0.25;  ///< Object pixels have albedo above this fraction of the 95th percentile.
  double sphere_margin = 1.15;           ///< Sphere discs (times this) are left out of the object.
  template <typename Self, typename Visit>
  static void Fields(Self& self, Visit&& visit) {
    visit("object_albedo_fraction", self.object_albedo_fraction,
          Opt().AtLeast(0).Below(1).Help("object pixels have albedo above this fraction of the 95th percentile"));
    visit("sphere_margin", self.sphere_margin, Opt().In(1, 10).Help("sphere discs (times this) are left out"));
  }
};

// `[align]` knobs of the align step beyond AlignmentOptions'.
struct AlignStepOptions {
  std::string init_poses;  ///< {view: cam_from_world} file of initial poses (non-virtual rigs).
  template <typename Self, typename Visit>
  static void Fields(Self& self, Visit&& visit) {
    visit("init_poses", self.init_poses, Opt().Help("{view name: cam_from_world} file of initial poses"));
  }
};

// The parameters of each step: option tables (core/options.h), read from the config's tables
// (every field optional), checked, and hashed into each step's stamp from the same tables, so a
// knob added to a table re-runs its step. The merge pipeline's tables are MergeOptions'.
struct Parameters {
  PsOptions ps;
  PsStepOptions ps_step;
  AlignStepOptions align_step;
  MergeOptions merge;

  Parameters() { ps.near_light = true; }  // the rig's lights are near; `[ps] near_light = false` for far ones

  Json PsJson() const {
    Json j = OptionFieldsToJson(ps, OptionFieldsJson::kTrackedOnly);
    j.update(OptionFieldsToJson(ps_step, OptionFieldsJson::kTrackedOnly));
    j.update(OptionFieldsToJson(align_step, OptionFieldsJson::kTrackedOnly));  // ps writes the initial poses
    j["solver_revision"] = kPsSolverRevision;
    return j;
  }
  Json AlignJson() const {
    Json j = OptionFieldsToJson(align_step, OptionFieldsJson::kTrackedOnly);
    j["align"] = OptionFieldsToJson(merge.alignment, OptionFieldsJson::kTrackedOnly);
    j["skip_alignment"] = merge.skip_alignment;
    return j;
  }
  Json MergeJson() const { return merge.ToJson(OptionFieldsJson::kTrackedOnly); }
};

Status ReadParameters(const fs::path& path, Parameters* p, std::string* run) {
  if (path.empty()) return Status::Ok();
  M23_ASSIGN_OR_RETURN(auto doc, ConfigDocument::FromFile(path));
  ConfigSection root = doc->Root();
  root.Section("process").Read("run", run);
  ReadOptionFields(root.Section("ps"), &p->ps);
  ReadOptionFields(root.Section("ps"), &p->ps_step);
  p->merge.ReadConfig(root);
  ReadOptionFields(root.Section("align"), &p->align_step);
  M23_RETURN_IF_ERROR(doc->Finish());
  const std::string where = path.string() + ": ";
  PsOptions ps_check = p->ps;  // the camera and depth of near lights come from the rig, later
  ps_check.near_light = false;
  if (Status s = ps_check.Check(); !s.ok()) return InvalidInput(where + s.message());
  if (Status s = CheckOptionFields(p->ps_step); !s.ok()) return InvalidInput(where + "ps: " + s.message());
  if (Status s = p->merge.Check(); !s.ok()) return InvalidInput(where + s.message());
  return Status::Ok();
}

template <typename Options>
void AppendFields(const Options& options, const std::string& table, const std::string& step,
                  std::vector<ProcessConfigField>* out) {
  for (OptionFieldInfo& f : DescribeOptionFields(options)) out->push_back({table, step, std::move(f)});
}

// Everything the steps share.
struct Context {
  ProcessOptions options;
  Session session;
  RigConfig rig;
  Parameters params;
  fs::path run_dir;
  fs::path truth_dir;                         // SESSION/truth when it exists
  std::map<std::string, std::string> hashes;  // step -> input hash
};

std::string FramesDigest(const Session& session) {
  std::string all;
  for (const FrameRecord& f : session.frames()) {
    for (const FrameFile& file : f.files) all += file.path + ":" + file.sha256 + "\n";
  }
  return Sha256OfBytes(all);
}

// The views as the session records them (names, nominal poses, tied): the ps step copies the
// poses into each view's camera.json.
std::string ViewsDigest(const Session& session) {
  Json views = Json::array();
  for (const ViewInfo& v : session.views()) {
    views.push_back({{"name", v.name},
                     {"tied", v.tied},
                     {"nominal", v.nominal_cam_from_world ? Rigid3dToJson(*v.nominal_cam_from_world) : Json()}});
  }
  return Sha256OfBytes(DumpJson(views));
}

// The initial-pose file's SHA-256, or "" when none is given.
StatusOr<std::string> InitPosesDigest(const Context& c) {
  if (c.params.align_step.init_poses.empty()) return std::string();
  return Sha256OfFile(c.params.align_step.init_poses);
}

StatusOr<std::string> MeshDigest(const Context& c) {
  if (!c.options.mesh.empty()) return Sha256OfFile(c.options.mesh);
  if (!c.truth_dir.empty()) {
    M23_ASSIGN_OR_RETURN(const std::string truth, Sha256OfFile(c.truth_dir / "object.ply"));
    return "simulated-from-truth:" + truth;
  }
  return InvalidInput(
      "process: align needs the coarse scan (--mesh FILE); this session has no truth to simulate one from");
}

// The coarse mesh: the given scan, or the virtual truth smoothed with sigma = 4 mean edge lengths.
StatusOr<Mesh> CoarseMesh(const Context& c) {
  if (!c.options.mesh.empty()) return ReadMesh(c.options.mesh);
  M23_ASSIGN_OR_RETURN(Mesh mesh, ReadMesh(c.truth_dir / "object.ply"));
  MeshSmoothingOptions smoothing;
  smoothing.sigma = 4 * MeanEdgeLength(mesh);
  M23_RETURN_IF_ERROR(SmoothMesh(smoothing, &mesh));
  mesh.normals.clear();
  ComputeVertexNormals(&mesh);
  return mesh;
}

// ---- steps ----------------------------------------------------------------------------------------

StatusOr<Json> RunCalibrate(Context& c, const fs::path& out) {
  M23_ASSIGN_OR_RETURN(const SessionCalibrationResult result, CalibrateSession(c.session, c.rig, out));
  if (!result.usable()) return Failed("calibrate: " + result.message);
  Json metrics = Json::object();
  for (const ViewCalibration& v : result.views) {
    Json view = {{"lights", v.result.lights_calibrated}};
    if (!v.truth_errors.is_null()) {
      view["direction_error_mean_deg"] = v.truth_errors["direction_error_deg"]["mean"];
      view["direction_error_max_deg"] = v.truth_errors["direction_error_deg"]["max"];
      view["intensity_error_mean"] = v.truth_errors["intensity_error"]["mean_abs"];
      view["intensity_error_max"] = v.truth_errors["intensity_error"]["max_abs"];
    }
    metrics[v.view] = view;
  }
  return metrics;
}

// The initial pose of a view: the virtual turntable's, or the init_poses file's.
StatusOr<std::optional<Rigid3d>> InitialPose(const Context& c, int view) {
  if (!c.params.align_step.init_poses.empty()) {
    // The one pose-file form, {view name: cam_from_world}, keyed by the views' folder names.
    M23_ASSIGN_OR_RETURN(const Json poses, ReadJsonFile(c.params.align_step.init_poses));
    const std::string name = ViewDirName(view);
    if (!poses.is_object() || !poses.contains(name)) {
      return InvalidInput(c.params.align_step.init_poses +
                          ": expected an object {view name: cam_from_world} with view '" + name + "'");
    }
    M23_ASSIGN_OR_RETURN(Rigid3d pose, Rigid3dFromJson(poses[name], c.params.align_step.init_poses + " view " + name));
    return std::optional<Rigid3d>(pose);
  }
  // The rig's nominal pose, recorded in the session at capture time.
  return c.session.views()[view].nominal_cam_from_world;
}

// A view's frames in its lights' order (matched by file name), their channels, and its ambient frame.
struct ViewFrames {
  std::vector<fs::path> files;
  std::vector<int> channels;
  fs::path ambient;
};

StatusOr<ViewFrames> MatchFramesToLights(const Context& c, const ViewInfo& view, const LightSet& lights,
                                         const fs::path& lights_file) {
  ViewFrames out;
  const auto view_frames = c.session.FramesOfView(view.index);
  for (const FrameRecord* f : view_frames) {
    if (f->light == kAmbientLight) out.ambient = c.session.PathOf(f->files.front());
  }
  for (const Light& l : lights.lights) {
    const FrameRecord* match = nullptr;
    for (const FrameRecord* f : view_frames) {
      if (fs::path(f->files.front().path).filename() == l.image) match = f;
    }
    if (!match) {
      return InvalidInput(lights_file.string() + ": image '" + l.image + "' is not a frame of view " + view.name);
    }
    out.files.push_back(c.session.PathOf(match->files.front()));
    out.channels.push_back(match->light);
  }
  return out;
}

// Near lights. A light the calibration triangulated (two or more mirror spheres) keeps that
// position, and lights.json gives its radiant intensity already (light_calibration.h); its
// direction is the mean of the mirrors', so a ray from one mirror would miss it. Any other light
// goes on its calibrated ray from the mirror at the distance of its nominal position
// (PlaceNearLight). Returns false, leaving the lights distant, when the spheres' centres or a
// light's distance are unknown.
bool PlaceNearLights(const Context& c, const CalibratedSpheres& spheres, const std::vector<int>& channels,
                     LightSet* lights) {
  if (!spheres.mirror || !spheres.matte) return false;
  const std::vector<LightInfo> session_lights = SessionLights(c.session, c.rig);
  std::vector<std::optional<Eigen::Vector3d>> nominal(channels.size());
  for (size_t i = 0; i < channels.size(); ++i) {
    for (const LightInfo& l : session_lights) {
      if (l.channel == channels[i] && l.nominal_position) nominal[i] = l.nominal_position;
    }
    if (!nominal[i] && !(i < lights->lights.size() && lights->lights[i].position)) return false;
  }
  const Eigen::Vector3d scene_centre(0, 0, c.rig.object_distance_m);
  for (size_t i = 0; i < lights->lights.size(); ++i) {
    Light& light = lights->lights[i];
    if (light.position) {
      light.direction = (*light.position - scene_centre).normalized();
    } else {
      PlaceNearLight(*spheres.mirror, (*nominal[i] - *spheres.mirror).norm(), *spheres.matte, scene_centre, &light);
    }
  }
  return true;
}

// Everything but the spheres (their discs times `margin`).
cv::Mat MaskWithoutSpheres(cv::Size size, const CalibratedSpheres& spheres, double margin) {
  cv::Mat mask(size, CV_8U, cv::Scalar(255));
  for (const auto& [center, radius] : spheres.discs) {
    cv::circle(mask, cv::Point(cvRound(center.x()), cvRound(center.y())), cvRound(radius * margin), cv::Scalar(0),
               cv::FILLED);
  }
  return mask;
}

// Keeps the object in `result`: pixels of bright albedo (the backdrop is black velvet), above
// `fraction` of the 95th percentile. Returns the object mask.
StatusOr<cv::Mat> KeepObject(double fraction, const std::string& view, PsResult* result) {
  cv::Mat albedo_mean;
  cv::transform(result->albedo, albedo_mean, cv::Matx13f(1.f / 3, 1.f / 3, 1.f / 3));
  std::vector<float> values;
  for (int y = 0; y < albedo_mean.rows; ++y)
    for (int x = 0; x < albedo_mean.cols; ++x)
      if (result->normals.mask.at<uint8_t>(y, x)) values.push_back(albedo_mean.at<float>(y, x));
  if (values.empty()) return Failed("ps: view " + view + ": no pixel has a normal");
  std::nth_element(values.begin(), values.begin() + values.size() * 95 / 100, values.end());
  const float threshold = fraction * values[values.size() * 95 / 100];
  cv::Mat object = (albedo_mean > threshold) & result->normals.mask;
  result->normals.mask = object;
  result->normals.normals.setTo(cv::Scalar::all(0), ~object);
  return object;
}

// The view's camera.json (intrinsics, initial pose, tied, the true pose when simulated), and
// into `metrics` the normals' errors against the truth when there is one.
StatusOr<Json> ViewCameraJson(const Context& c, const ViewInfo& view, const NormalMap& normals, Json* metrics) {
  M23_ASSIGN_OR_RETURN(const std::optional<Rigid3d> init, InitialPose(c, view.index));
  Json camera = {{"intrinsics", CameraIntrinsicsToJson(*c.rig.intrinsics)},
                 {"cam_from_world_init", Rigid3dToJson(init.value_or(Rigid3d()))},
                 {"init_known", init.has_value()},
                 // Poses from the turntable of the rig are tied: one object pose for all views.
                 {"tied", c.params.align_step.init_poses.empty() && view.tied}};
  if (c.truth_dir.empty()) return camera;
  const fs::path truth_view = c.truth_dir / "views" / ViewDirName(view.index);
  M23_ASSIGN_OR_RETURN(const ViewCamera truth_camera, ReadViewCamera(truth_view / "camera.json"));
  if (truth_camera.cam_from_world_true)
    camera["cam_from_world_true"] = Rigid3dToJson(*truth_camera.cam_from_world_true);
  M23_ASSIGN_OR_RETURN(const NormalMap truth, ReadNormalMap(truth_view / "normals.exr", truth_view / "mask.png"));
  const AngularErrorStats errors = CompareNormalMaps(normals, truth);
  (*metrics)["normal_error_mean_deg"] = errors.mean_deg;
  (*metrics)["normal_error_median_deg"] = errors.median_deg;
  (*metrics)["normal_error_p95_deg"] = errors.p95_deg;
  return camera;
}

StatusOr<Json> RunPs(Context& c, const fs::path& out) {
  auto log = GetLogger("process");
  if (!c.rig.intrinsics)
    return InvalidInput("ps: the rig profile gives no [intrinsics] (needed for near lights and the merge)");
  const DecodeOptions decode = c.rig.capture.frames.decode;
  const ImageDecoder decoder = [decode](const fs::path& path) -> StatusOr<LinearImage> {
    M23_ASSIGN_OR_RETURN(DecodedImage d, DecodeImage(path, decode));
    return LinearImage{d.image, d.metadata.saturation_level};
  };
  Json metrics = Json::object();
  for (const ViewInfo& view : c.session.views()) {
    const fs::path view_calib = c.run_dir / "calibrate" / view.name;
    M23_ASSIGN_OR_RETURN(LightSet lights, ReadLightFile(view_calib / "lights.json"));
    M23_ASSIGN_OR_RETURN(const CalibratedSpheres spheres, ReadCalibratedSpheres(view_calib / "spheres.json"));
    M23_ASSIGN_OR_RETURN(const ViewFrames frames, MatchFramesToLights(c, view, lights, view_calib / "lights.json"));
    PsOptions ps = c.params.ps;
    const bool near = ps.near_light && PlaceNearLights(c, spheres, frames.channels, &lights);
    ps.near_light = near;
    if (near) {
      ps.intrinsics = *c.rig.intrinsics;
      ps.near_depth = c.rig.object_distance_m;
    } else {
      for (Light& light : lights.lights) light.position.reset();  // distant: directions only
    }
    M23_RETURN_IF_ERROR(EnsureDirectory(out / "scratch"));
    M23_ASSIGN_OR_RETURN(auto stack, OpenImageFiles(frames.files, frames.ambient, decoder, out / "scratch",
                                                    ps.tile_rows, ps.threads, RowDecoderOpener(decode)));
    const cv::Mat mask =
        MaskWithoutSpheres(cv::Size(stack->width(), stack->height()), spheres, c.params.ps_step.sphere_margin);
    log->info("ps: view {}: {} lights ({} lights)", view.name, frames.files.size(), near ? "near" : "distant");
    M23_ASSIGN_OR_RETURN(PsResult result, RunPhotometricStereo(*stack, lights, mask, ps));
    stack.reset();
    fs::remove_all(out / "scratch");
    M23_ASSIGN_OR_RETURN(const cv::Mat object, KeepObject(c.params.ps_step.object_albedo_fraction, view.name, &result));
    const fs::path view_dir = out / "views" / ViewDirName(view.index);
    M23_RETURN_IF_ERROR(WritePsOutputs(result, view_dir));
    Json view_metrics = {{"pixels", cv::countNonZero(object)}, {"near_light", near}};
    M23_ASSIGN_OR_RETURN(const Json camera, ViewCameraJson(c, view, result.normals, &view_metrics));
    M23_RETURN_IF_ERROR(WriteJsonFile(view_dir / "camera.json", camera));
    metrics[view.name] = view_metrics;
  }
  return metrics;
}

StatusOr<Json> RunAlign(Context& c, const fs::path& out) {
  M23_ASSIGN_OR_RETURN(const Mesh coarse, CoarseMesh(c));
  M23_RETURN_IF_ERROR(WriteMeshPly(out / "coarse.ply", coarse));
  M23_ASSIGN_OR_RETURN(const std::vector<ViewInput> views, ReadViews(c.run_dir / "ps" / "views"));
  for (const ViewInput& view : views) {
    M23_ASSIGN_OR_RETURN(const Json camera, ReadJsonFile(c.run_dir / "ps" / "views" / view.name / "camera.json"));
    if (!camera.value("init_known", true)) {
      return InvalidInput("align: view " + view.name +
                          " has no initial pose: give [align] init_poses = \"poses.json\" in the --config file");
    }
  }
  M23_ASSIGN_OR_RETURN(auto caster, RayCaster::Create(coarse));
  // The merge pipeline's first pass, stamped apart because it is the slow part and depends on
  // nothing the later steps tune.
  M23_ASSIGN_OR_RETURN(const ViewsAlignment aligned,
                       AlignViews(*caster, views, c.params.merge.alignment, c.params.merge.skip_alignment));
  M23_RETURN_IF_ERROR(WriteJsonFile(out / "poses.json", aligned.PosesJson(views)));
  const Json per_view = aligned.ToJson(views);
  M23_RETURN_IF_ERROR(WriteJsonFile(out / "alignment.json", per_view));
  Json metrics = Json::object();
  for (const Json& v : per_view) {
    Json m = {{"energy", v["energy"]},
              {"overlap", v["overlap"]},
              {"evaluations", v["evaluations"]},
              {"seconds", v["seconds"]},
              {"usable", v["usable"]}};
    if (v.contains("rotation_error_deg")) {
      m["rotation_error_deg"] = v["rotation_error_deg"];
      m["translation_error_frac"] = v["translation_error_frac"];
    }
    metrics[v["name"].get<std::string>()] = m;
  }
  return metrics;
}

// The align step's output as the pipeline's first-pass alignment.
StatusOr<ViewsAlignment> ReadAlignment(const Context& c, const std::vector<ViewInput>& views, const Mesh& coarse) {
  const fs::path dir = c.run_dir / "align";
  M23_ASSIGN_OR_RETURN(const std::vector<Rigid3d> poses, ReadPoseFile(dir / "poses.json", views));
  M23_ASSIGN_OR_RETURN(const Json per_view, ReadJsonFile(dir / "alignment.json"));
  if (!per_view.is_array() || per_view.size() != views.size()) {
    return InvalidInput((dir / "alignment.json").string() + ": expected one entry per view");
  }
  const Sphere sphere = BoundingSphere(coarse.vertices);
  ViewsAlignment aligned;
  for (size_t i = 0; i < views.size(); ++i) {
    AlignmentResult a;
    a.cam_from_world = poses[i];
    const Json& v = per_view[i];
    if (!v.is_object()) return InvalidInput((dir / "alignment.json").string() + ": entry is not an object");
    a.energy = v.value("energy", 0.0);
    a.initial_energy = v.value("initial_energy", 0.0);
    a.overlap = v.value("overlap", 0.0);
    a.evaluations = v.value("evaluations", 0);
    a.seconds = v.value("seconds", 0.0);
    a.usable = v.value("usable", false);
    a.reason = v.value("reason", std::string());
    aligned.alignments.push_back(a);
    std::optional<PoseError> error;
    if (views[i].camera.cam_from_world_true)
      error = ComparePoses(poses[i], *views[i].camera.cam_from_world_true, sphere);
    aligned.pose_errors.push_back(error);
  }
  return aligned;
}

StatusOr<Json> RunMerge(Context& c, const fs::path& out) {
  M23_ASSIGN_OR_RETURN(const Mesh coarse, ReadMesh(c.run_dir / "align" / "coarse.ply"));
  M23_ASSIGN_OR_RETURN(const std::vector<ViewInput> views, ReadViews(c.run_dir / "ps" / "views"));
  M23_ASSIGN_OR_RETURN(const ViewsAlignment first, ReadAlignment(c, views, coarse));
  auto log = GetLogger("process");
  const MergeProgress progress = [&log](int done, int total, const std::string& what) {
    log->info("merge: {}/{} {}", done, total, what);
  };
  M23_ASSIGN_OR_RETURN(const MergeResult merged, RunMergePipeline(coarse, views, c.params.merge, &first, progress));
  Mesh blended = merged.first_mesh;
  blended.normals = merged.first_blend.normals;
  blended.face_normals = merged.first_blend.face_normals;
  M23_RETURN_IF_ERROR(WriteMeshPly(out / "blended.ply", blended));
  M23_RETURN_IF_ERROR(WriteMeshPly(out / "enhanced.ply", merged.mesh));
  M23_RETURN_IF_ERROR(WriteJsonFile(out / "poses.json", merged.alignment.PosesJson(views)));
  Json metrics = merged.ToJson(views);
  if (!c.truth_dir.empty()) {
    M23_ASSIGN_OR_RETURN(const Mesh truth, ReadMesh(c.truth_dir / "object.ply"));
    EvaluationOptions eval;
    M23_ASSIGN_OR_RETURN(const EvaluationResult before, EvaluateMesh(coarse, truth, eval));
    M23_ASSIGN_OR_RETURN(const EvaluationResult after, EvaluateMesh(merged.mesh, truth, eval));
    metrics["coarse"] = before.ToJson();
    metrics["enhanced"] = after.ToJson();
    metrics["rms_ratio"] = after.rms_over_radius / before.rms_over_radius;
    metrics["normal_ratio"] = after.normal_mean_deg / before.normal_mean_deg;
  }
  return metrics;
}

StatusOr<Json> RunReport(Context& c, const fs::path& out) {
  ReportInputs inputs;
  inputs.session = c.session.dir();
  inputs.run_dir = c.run_dir;
  inputs.truth_dir = c.truth_dir;
  inputs.session_id = c.session.header().session_id;
  inputs.rig_name = c.rig.name;
  for (const ViewInfo& v : c.session.views()) inputs.views.push_back(v.name);
  M23_RETURN_IF_ERROR(WriteReport(inputs, out));
  return Json{{"report", (c.run_dir / "report" / "report.html").string()}};
}

// A step: its parameters (the option tables' tracked fields, written into its stamp for the
// report), the hashes of what else it reads, and its work. Its stamp's hash is HashOf of both.
struct StepDef {
  std::string name;
  std::function<Json(const Parameters&)> params;
  std::function<StatusOr<std::vector<std::string>>(Context&)> inputs;
  std::function<StatusOr<Json>(Context&, const fs::path&)> run;
};

std::string HashOf(const std::string& step, const Json& params, const std::vector<std::string>& inputs) {
  Json j = {{"step", step}, {"params", params}, {"inputs", inputs}, {"version", M23_VERSION}};
  return Sha256OfBytes(DumpJson(j));
}

Json NoParams(const Parameters&) {
  return Json::object();
}

std::vector<StepDef> Steps() {
  using Inputs = StatusOr<std::vector<std::string>>;
  return {
      {"calibrate", NoParams,
       [](Context& c) -> Inputs {
         return std::vector<std::string>{FramesDigest(c.session), Sha256OfBytes(c.rig.text)};
       },
       RunCalibrate},
      {"ps", [](const Parameters& p) { return p.PsJson(); },
       [](Context& c) -> Inputs {
         // The ps step writes each view's initial pose (camera.json), so the pose file is an input.
         M23_ASSIGN_OR_RETURN(const std::string init, InitPosesDigest(c));
         return std::vector<std::string>{c.hashes["calibrate"], FramesDigest(c.session), ViewsDigest(c.session), init};
       },
       RunPs},
      {"align", [](const Parameters& p) { return p.AlignJson(); },
       [](Context& c) -> Inputs {
         M23_ASSIGN_OR_RETURN(const std::string mesh, MeshDigest(c));
         M23_ASSIGN_OR_RETURN(const std::string init, InitPosesDigest(c));
         return std::vector<std::string>{c.hashes["ps"], mesh, init};
       },
       RunAlign},
      {"merge", [](const Parameters& p) { return p.MergeJson(); },
       [](Context& c) -> Inputs { return std::vector<std::string>{c.hashes["align"]}; }, RunMerge},
      {"report", NoParams,
       [](Context& c) -> Inputs {
         return std::vector<std::string>{c.hashes["calibrate"], c.hashes["ps"], c.hashes["align"], c.hashes["merge"]};
       },
       RunReport},
  };
}

// Leftovers of a run that was killed: temporary step folders of processes no longer alive.
void RemoveLeftovers(const fs::path& run_dir) {
  std::error_code list_error;
  for (const auto& entry : fs::directory_iterator(run_dir, list_error)) {
    const std::string name = entry.path().filename().string();
    size_t at = name.rfind(".tmp-");
    if (at == std::string::npos) at = name.rfind(".old-");
    if (name.empty() || name[0] != '.' || at == std::string::npos || at == 0) continue;
    const pid_t pid = static_cast<pid_t>(std::atol(name.c_str() + at + 5));
    if (pid > 0 && pid != getpid() && kill(pid, 0) != 0) {
      std::error_code ignored;
      fs::remove_all(entry.path(), ignored);
      GetLogger("process")->info("removed {} left by an interrupted run", name);
    }
  }
}

// Moves `tmp` into place as `final`, keeping the old outputs until the new ones are there.
Status CommitStep(const fs::path& tmp, const fs::path& final) {
  std::error_code error;
  const fs::path old = final.parent_path() / ("." + final.filename().string() + ".old-" + std::to_string(getpid()));
  if (fs::exists(final)) {
    fs::rename(final, old, error);
    if (error) return IoError("cannot move " + final.string() + " aside: " + error.message());
  }
  fs::rename(tmp, final, error);
  if (error) {
    std::error_code ignored;
    if (fs::exists(old)) fs::rename(old, final, ignored);
    return IoError("cannot move " + tmp.string() + " into place: " + error.message());
  }
  fs::remove_all(old, error);
  return SyncDirectory(final.parent_path());
}

}  // namespace

std::vector<ProcessConfigField> ProcessConfigFields() {
  const Parameters p;
  std::vector<ProcessConfigField> out;
  AppendFields(p.ps, "ps", "ps", &out);
  AppendFields(p.ps_step, "ps", "ps", &out);
  AppendFields(p.merge.alignment, "align", "align", &out);
  AppendFields(p.align_step, "align", "ps", &out);  // ps copies the initial poses into camera.json
  AppendFields(p.merge.blending, "blend", "merge", &out);
  AppendFields(p.merge.subdivision, "blend", "merge", &out);
  AppendFields(p.merge.enhancement, "enhance", "merge", &out);
  AppendFields(p.merge.snapping, "snap", "merge", &out);
  AppendFields(p.merge, "merge", "merge", &out);
  for (ProcessConfigField& f : out) {
    if (f.field.key == "skip_alignment") f.step = "align";  // the align step uses it (and merge after it)
  }
  return out;
}

StatusOr<Json> ProcessStepParameters(const fs::path& config) {
  Parameters p;
  std::string run;
  M23_RETURN_IF_ERROR(ReadParameters(config, &p, &run));
  Json out = Json::object();
  for (const StepDef& step : Steps()) out[step.name] = step.params(p);
  return out;
}

const std::vector<std::string>& ProcessSteps() {
  static const std::vector<std::string> steps = [] {
    std::vector<std::string> names;
    for (const StepDef& step : Steps()) names.push_back(step.name);
    return names;
  }();
  return steps;
}

Status ProcessOptions::Check() const {
  if (session.empty()) return InvalidInput("process: give the session folder");
  for (const std::string& s : steps) {
    if (std::find(ProcessSteps().begin(), ProcessSteps().end(), s) == ProcessSteps().end()) {
      return InvalidInput("process: --steps: unknown step '" + s + "' (expected calibrate, ps, align, merge, report)");
    }
  }
  if (run.empty() || run.find('/') != std::string::npos || run == "." || run == ".." || run == "jobs") {
    return InvalidInput("process: run: '" + run + "' is not a valid folder name");
  }
  if (!mesh.empty() && !fs::is_regular_file(mesh)) return NotFound("process: --mesh: no such file " + mesh.string());
  if (!config.empty() && !fs::is_regular_file(config))
    return NotFound("process: --config: no such file " + config.string());
  return Status::Ok();
}

bool ProcessResult::HasStepsToRun() const {
  return std::any_of(steps.begin(), steps.end(), [](const StepOutcome& s) { return s.state == "to run"; });
}

Json ProcessResult::ToJson() const {
  Json list = Json::array();
  for (const StepOutcome& s : steps) {
    list.push_back({{"step", s.name},
                    {"state", s.state},
                    {"seconds", s.seconds},
                    {"message", s.message},
                    {"hash", s.hash},
                    {"metrics", s.metrics}});
  }
  return {{"status", status.ok() ? "ok" : "failed"},
          {"message", status.message()},
          {"run_dir", run_dir.string()},
          {"steps", list},
          {"seconds", seconds},
          {"metrics", metrics}};
}

std::string ProcessResult::Summary() const {
  std::string out;
  for (const StepOutcome& s : steps) {
    char line[256];
    std::snprintf(line, sizeof line, "%-10s %-8s %7.1f s  %s\n", s.name.c_str(), s.state.c_str(), s.seconds,
                  s.message.c_str());
    out += line;
  }
  out += status.ok() ? "done: " + run_dir.string() + "\n" : "failed: " + status.message() + "\n";
  return out;
}

ProcessResult RunProcess(const ProcessOptions& options_in,
                         const std::function<void(int, int, const std::string&)>& progress) {
  auto log = GetLogger("process");
  const auto start = SteadyClock::now();
  ProcessResult result;
  ProcessOptions options = options_in;
  Context c;
  auto fail = [&](Status status) {
    result.status = std::move(status);
    result.seconds = SecondsSince(start);
    return result;
  };
  if (Status s = ReadParameters(options.config, &c.params, &options.run); !s.ok()) return fail(s);
  if (Status s = options.Check(); !s.ok()) return fail(s);
  auto session = LoadSession(options.session);
  if (!session.ok()) return fail(session.status());
  if (session->status() != SessionStatus::kComplete) {
    return fail(InvalidInput("process: " + options.session.string() + " is not complete (" +
                             SessionStatusName(session->status()) + "); finish it with merge23d capture --resume"));
  }
  auto rig = LoadRigConfig(session->dir() / "rig.toml");
  if (!rig.ok()) return fail(rig.status());
  c.options = options;
  c.session = std::move(*session);
  c.rig = std::move(*rig);
  c.run_dir = c.session.dir() / "processed" / options.run;
  if (fs::exists(c.session.dir() / "truth" / "scene.json")) c.truth_dir = c.session.dir() / "truth";
  result.run_dir = c.run_dir;
  // Nothing is written or replaced outside the session, whatever links processed/ holds.
  if (Status s = CheckConfinedTo(c.session.dir(), c.run_dir); !s.ok()) return fail(s);
  if (!options.plan_only) {
    if (Status s = EnsureDirectory(c.run_dir); !s.ok()) return fail(s);
    RemoveLeftovers(c.run_dir);
  }
  if (!options.config.empty() && !options.plan_only) {
    auto text = ReadTextFile(options.config);
    if (text.ok()) (void)WriteFileAtomic(c.run_dir / "config.toml", *text);
  }

  const std::vector<StepDef> steps = Steps();
  const int n = static_cast<int>(steps.size());
  // nlohmann's exceptions (a session's or run's JSON file of the wrong shape) never leave a step:
  // they become InvalidInput naming the step.
  const auto guarded = [](const std::string& name, auto&& work) -> decltype(work()) {
    try {
      return work();
    } catch (const Json::exception& e) {
      return InvalidInput("process: step " + name + ": a JSON file it reads is malformed (" + e.what() + ")");
    }
  };
  for (int i = 0; i < n; ++i) {
    const StepDef& step = steps[i];
    StepOutcome outcome;
    outcome.name = step.name;
    const bool chosen = options.steps.empty() ||
                        std::find(options.steps.begin(), options.steps.end(), step.name) != options.steps.end();
    const Json params = step.params(c.params);
    auto hash = guarded(step.name, [&]() -> StatusOr<std::string> {
      M23_ASSIGN_OR_RETURN(const std::vector<std::string> inputs, step.inputs(c));
      return HashOf(step.name, params, inputs);
    });
    if (!hash.ok()) {
      outcome.state = "failed";
      outcome.message = hash.status().message();
      result.steps.push_back(outcome);
      return fail(hash.status());
    }
    outcome.hash = *hash;
    c.hashes[step.name] = *hash;
    const fs::path dir = c.run_dir / step.name;
    auto stamp = ReadJsonFile(dir / "stamp.json");
    // A stamp that is not ours (not an object with a string hash) makes the step stale.
    const bool fresh = stamp.ok() && stamp->is_object() && stamp->contains("hash") && (*stamp)["hash"].is_string() &&
                       (*stamp)["hash"].get<std::string>() == *hash;
    if (fresh && !(chosen && options.force)) {
      outcome.state = "skipped";
      outcome.message = "up to date";
      outcome.metrics = stamp->contains("metrics") ? (*stamp)["metrics"] : Json::object();
      result.metrics[step.name] = outcome.metrics;
      result.steps.push_back(outcome);
      log->info("{}: up to date, skipped", step.name);
      continue;
    }
    if (!chosen) {
      outcome.state = "not run";
      outcome.message = fresh ? "" : "stale: its inputs or parameters changed";
      result.steps.push_back(outcome);
      if (!fresh) {
        // Later chosen steps would read outputs that do not match; stop here.
        bool later_chosen = false;
        for (int j = i + 1; j < n; ++j) {
          later_chosen |= std::find(options.steps.begin(), options.steps.end(), steps[j].name) != options.steps.end();
        }
        if (later_chosen) {
          return fail(InvalidInput("process: step " + step.name + " is not up to date; include it in --steps"));
        }
      }
      continue;
    }
    if (options.plan_only) {
      outcome.state = "to run";
      outcome.message = fresh ? "forced" : stamp.ok() ? "stale: its inputs or parameters changed" : "not run yet";
      result.steps.push_back(outcome);
      continue;
    }
    if (options.stop && options.stop->load()) return fail(Cancelled("process: stopped before step " + step.name));
    if (progress) progress(i + 1, n, step.name);
    log->info("progress: step {} {}/{}", step.name, i + 1, n);
    const fs::path tmp = c.run_dir / ("." + step.name + ".tmp-" + std::to_string(getpid()));
    std::error_code ignored;
    fs::remove_all(tmp, ignored);
    const auto step_start = SteadyClock::now();
    Status made = EnsureDirectory(tmp);
    StatusOr<Json> metrics = made.ok() ? guarded(step.name, [&] { return step.run(c, tmp); }) : StatusOr<Json>(made);
    outcome.seconds = SecondsSince(step_start);
    if (!metrics.ok()) {
      fs::remove_all(tmp, ignored);
      outcome.state = "failed";
      outcome.message = metrics.status().message();
      result.steps.push_back(outcome);
      return fail(metrics.status());
    }
    const Json stamp_json = {
        {"step", step.name},          {"hash", *hash},        {"version", M23_VERSION}, {"finished", UtcTimestampNow()},
        {"seconds", outcome.seconds}, {"parameters", params}, {"metrics", *metrics}};
    Status committed = WriteJsonFile(tmp / "stamp.json", stamp_json);
    if (committed.ok()) committed = CommitStep(tmp, dir);
    if (!committed.ok()) {
      fs::remove_all(tmp, ignored);
      outcome.state = "failed";
      outcome.message = committed.message();
      result.steps.push_back(outcome);
      return fail(committed);
    }
    outcome.state = "done";
    outcome.metrics = *metrics;
    result.metrics[step.name] = *metrics;
    result.steps.push_back(outcome);
    log->info("{}: done in {:.1f} s", step.name, outcome.seconds);
  }
  result.seconds = SecondsSince(start);
  if (!options.plan_only) (void)WriteJsonFile(c.run_dir / "metrics.json", result.ToJson());
  return result;
}

}  // namespace m23
