#include "capture/session_calibration.h"

#include <chrono>
#include <cmath>
#include <optional>

#include "core/file_util.h"
#include "core/geometry.h"
#include "core/logging.h"
#include "image/decode.h"
#include "reconstruct/synthetic.h"

namespace m23 {

namespace fs = std::filesystem;

namespace {

Eigen::Vector3d Vec3(const Json& j) {
  return {j.at(0).get<double>(), j.at(1).get<double>(), j.at(2).get<double>()};
}

}  // namespace

bool SessionCalibrationResult::usable() const {
  if (views.empty()) return false;
  for (const ViewCalibration& v : views) {
    if (!v.result.usable()) return false;
  }
  return true;
}

Json SessionCalibrationResult::ToJson() const {
  Json list = Json::array();
  for (const ViewCalibration& v : views) {
    Json view = {{"view", v.view},
                 {"usable", v.result.usable()},
                 {"message", v.result.message},
                 {"spheres", v.result.spheres.spheres.size()},
                 {"lights_calibrated", v.result.lights_calibrated},
                 {"lights", v.result.lights.size()},
                 {"mean_matte_residual", v.result.mean_matte_residual},
                 {"warnings", v.result.warnings},
                 {"seconds", v.result.seconds}};
    if (!v.truth_errors.is_null()) view["truth_errors"] = v.truth_errors;
    list.push_back(view);
  }
  return {{"usable", usable()}, {"message", message}, {"warnings", warnings}, {"seconds", seconds}, {"views", list}};
}

LightCalibrationOptions CalibrationOptionsFor(const RigConfig& rig) {
  LightCalibrationOptions options;
  const SphereSettings& s = rig.spheres;
  options.spheres.mirror_count = s.mirror_count;
  options.spheres.matte_count = s.matte_count;
  options.spheres.min_radius_px = s.min_radius_px;
  options.spheres.max_radius_px = s.max_radius_px;
  options.spheres.mirror_radius_m = s.mirror_radius_m;
  options.spheres.matte_radius_m = s.matte_radius_m;
  options.spheres.hints = s.hints;
  options.max_sphere_disagreement_deg = s.disagreement_warn_deg;
  options.max_nominal_deviation_deg = s.nominal_deviation_warn_deg;
  // Nominal directions are set per view once the mirror's 3D centre is known (CalibrateSession):
  // the ring's directions at the object centre are not the directions at the sphere, 10 cm away.
  return options;
}

StatusOr<Json> CompareWithTruth(const LightCalibrationResult& result, const fs::path& scene_json,
                                const fs::path& view_lights_json) {
  M23_ASSIGN_OR_RETURN(Json scene, ReadJsonFile(scene_json));
  if (!view_lights_json.empty() && fs::exists(view_lights_json)) {  // a hand-held flash: this view's own
    M23_ASSIGN_OR_RETURN(const Json view_lights, ReadJsonFile(view_lights_json));
    if (!view_lights.contains("lights")) return InvalidInput(view_lights_json.string() + ": no 'lights'");
    scene["lights"] = view_lights["lights"];
  }
  try {
    const Json& spheres = scene.at("spheres");
    std::vector<int> mirrors;
    int matte = -1;
    for (size_t i = 0; i < spheres.size(); ++i) {
      const std::string kind = spheres[i].at("kind").get<std::string>();
      if (kind == "mirror") mirrors.push_back(static_cast<int>(i));
      if (kind == "matte" && matte < 0) matte = static_cast<int>(i);
    }
    std::map<int, const Json*> truth;
    double mean_irradiance = 0;
    int counted = 0;
    for (const Json& light : scene.at("lights")) {
      truth[light.at("channel").get<int>()] = &light;
    }
    for (const CalibratedLight& light : result.lights) {
      if (auto it = truth.find(light.channel); it != truth.end() && matte >= 0) {
        mean_irradiance += it->second->at("at_spheres").at(matte).at("irradiance").get<double>();
        ++counted;
      }
    }
    if (counted > 0) mean_irradiance /= counted;
    Json lights = Json::array();
    double sum_dir = 0, max_dir = 0, sum_int = 0, max_int = 0, sum_pos = 0, max_pos = 0;
    int n_dir = 0, n_int = 0, n_pos = 0;
    for (const CalibratedLight& light : result.lights) {
      auto it = truth.find(light.channel);
      if (it == truth.end()) continue;
      Json entry = {{"channel", light.channel}};
      if (!mirrors.empty() && light.usable) {
        // As the calibration defines it: the mean of the directions at the mirror spheres.
        Eigen::Vector3d truth_direction = Eigen::Vector3d::Zero();
        for (int m : mirrors) truth_direction += Vec3(it->second->at("at_spheres").at(m).at("direction"));
        const double error = AngleBetweenDeg(light.direction, truth_direction.normalized());
        entry["direction_error_deg"] = error;
        sum_dir += error;
        max_dir = std::max(max_dir, error);
        ++n_dir;
      }
      if (light.position_in_cam && it->second->contains("position_m") && matte >= 0) {
        // A near light's position (two mirrors), as a fraction of its distance from the matte sphere.
        const Eigen::Vector3d truth_position = Vec3(it->second->at("position_m"));
        const Eigen::Vector3d matte_center = Vec3(spheres[matte].at("center_m"));
        const double error = (*light.position_in_cam - truth_position).norm() / (truth_position - matte_center).norm();
        entry["position_error"] = error;
        sum_pos += error;
        max_pos = std::max(max_pos, error);
        ++n_pos;
      }
      if (matte >= 0 && light.intensity > 0 && mean_irradiance > 0) {
        const double expected = it->second->at("at_spheres").at(matte).at("irradiance").get<double>() / mean_irradiance;
        const double error = light.intensity / expected - 1;
        entry["intensity_error"] = error;
        sum_int += std::abs(error);
        max_int = std::max(max_int, std::abs(error));
        ++n_int;
      }
      lights.push_back(entry);
    }
    return Json{
        {"lights", lights},
        {"direction_error_deg", {{"mean", n_dir ? sum_dir / n_dir : 0.0}, {"max", max_dir}, {"count", n_dir}}},
        {"intensity_error", {{"mean_abs", n_int ? sum_int / n_int : 0.0}, {"max_abs", max_int}, {"count", n_int}}},
        {"position_error", {{"mean", n_pos ? sum_pos / n_pos : 0.0}, {"max", max_pos}, {"count", n_pos}}}};
  } catch (const Json::exception& e) {
    return InvalidInput(scene_json.string() + ": not a virtual scene's truth: " + e.what());
  }
}

StatusOr<SessionCalibrationResult> CalibrateSession(const Session& session, const RigConfig& rig,
                                                    const fs::path& calib_dir) {
  auto log = GetLogger("calibration");
  const auto start = std::chrono::steady_clock::now();
  SessionCalibrationResult out;
  const LightCalibrationOptions base = CalibrationOptionsFor(rig);
  const std::vector<LightInfo> lights = SessionLights(session, rig);
  const CameraIntrinsics* intrinsics = rig.intrinsics ? &*rig.intrinsics : nullptr;
  if (!intrinsics) out.warnings.push_back("no [intrinsics] in the rig profile: orthographic calibration");
  const fs::path final_dir = calib_dir.empty() ? session.dir() / "calib" : calib_dir;
  const fs::path failed_dir = fs::path(final_dir.string() + ".failed");
  if (calib_dir.empty()) {  // in the session: calib/ and calib.failed/ must not lead out of it
    M23_RETURN_IF_ERROR(CheckConfinedTo(session.dir(), final_dir));
    M23_RETURN_IF_ERROR(CheckConfinedTo(session.dir(), failed_dir));
  }
  // Written aside and moved into place whole at the end: an error, or a calibration that is not
  // usable, leaves a previous good calibration as it was (an unusable one goes to calib.failed/).
  M23_ASSIGN_OR_RETURN(StagedOutputDir staged, StagedOutputDir::Make(final_dir, StagedOutputDir::Mode::kReplaceFolder));
  const fs::path calib = staged.path();
  for (const ViewInfo& view : session.views()) {
    std::vector<const FrameRecord*> lit;
    const FrameRecord* ambient_frame = nullptr;
    for (const FrameRecord* f : session.FramesOfView(view.index)) {
      if (f->light == kAmbientLight) {
        ambient_frame = f;
      } else {
        lit.push_back(f);
      }
    }
    if (lit.empty()) return InvalidInput(session.dir().string() + ": view " + view.name + " has no lit frame");
    std::vector<CalibrationFrame> frames;
    for (const FrameRecord* f : lit) frames.push_back({f->light, fs::path(f->files.front().path).filename().string()});
    int saturation = 65535;
    auto decode = [&](const FrameRecord& f) -> StatusOr<cv::Mat> {
      M23_ASSIGN_OR_RETURN(DecodedImage d, DecodeImage(session.PathOf(f.files.front()), rig.capture.frames.decode));
      saturation = d.metadata.saturation_level;
      return d.image;
    };
    const FrameLoader load = [&](int i) { return decode(*lit[i]); };
    cv::Mat ambient;
    if (ambient_frame) {
      M23_ASSIGN_OR_RETURN(ambient, decode(*ambient_frame));
    }
    // The highlight frames (a short exposure of each light), when the session has them for every light.
    std::vector<const FrameRecord*> highlight_lit;
    for (const FrameRecord* f : lit) {
      if (const FrameRecord* h = session.FindFrame(view.index, f->light, true)) highlight_lit.push_back(h);
    }
    std::optional<HighlightFrames> highlights;
    if (highlight_lit.size() == lit.size()) {
      highlights.emplace();
      highlights->load = [&](int i) { return decode(*highlight_lit[i]); };
      if (const FrameRecord* h = session.FindFrame(view.index, kAmbientLight, true)) {
        M23_ASSIGN_OR_RETURN(highlights->ambient, decode(*h));
      } else if (ambient_frame) {
        out.warnings.push_back(view.name +
                               ": no ambient highlight frame; the highlights are found with nothing subtracted");
      }
    } else if (!highlight_lit.empty()) {
      out.warnings.push_back(view.name + ": highlight frames for " + std::to_string(highlight_lit.size()) + " of " +
                             std::to_string(lit.size()) + " lights; the highlights are taken from the lit frames");
    }
    const HighlightFrames* highlight_frames = highlights ? &*highlights : nullptr;
    LightCalibrationOptions options = base;
    if (!ambient_frame) (void)load(0);  // learn the saturation level (decoding the ambient taught it)
    options.highlight.saturation_level = saturation;
    log->info("view {}: calibrating {} lights", view.name, lit.size());
    M23_ASSIGN_OR_RETURN(LightCalibrationResult result,
                         CalibrateLights(frames, load, ambient, intrinsics, options, view.index, highlight_frames));
    // With the ring's nominal LED positions and the mirrors' 3D centres, the LEDs' mean distance
    // removes the parallax of the highlight's offset from each sphere's centre
    // (docs/light-calibration.md).
    std::vector<Eigen::Vector3d> mirror_centers;
    for (const DetectedSphere& s : result.spheres.spheres) {
      if (s.kind == SphereKind::kMirror && s.center_in_cam) mirror_centers.push_back(*s.center_in_cam);
    }
    double distance = 0;
    int n = 0;
    for (const LightInfo& light : lights) {
      for (const Eigen::Vector3d& center : mirror_centers) {
        if (!light.nominal_position) continue;
        distance += (*light.nominal_position - center).norm();
        ++n;
      }
    }
    if (n == 0 && !mirror_centers.empty()) {
      // Lights the rig does not know (a hand-held flash), triangulated by two mirrors: their mean
      // distance removes most of the parallax (what is left scales with the spread of distances).
      for (const CalibratedLight& light : result.lights) {
        for (const Eigen::Vector3d& center : mirror_centers) {
          if (!light.position_in_cam) continue;
          distance += (*light.position_in_cam - center).norm();
          ++n;
        }
      }
      if (n > 0 && result.spheres.usable()) {
        options.nominal_light_distance_m = distance / n;
        M23_ASSIGN_OR_RETURN(result, CalibrateLightsWithSpheres(frames, load, ambient, intrinsics, result.spheres,
                                                                options, highlight_frames));
      }
      n = 0;
    }
    if (n > 0 && result.spheres.usable()) {
      options.nominal_light_distance_m = distance / n;
      // Compare each light with its nominal direction where it is measured: at the mirrors, as
      // their mean (what a light's calibrated direction is with several mirrors).
      options.nominal_directions.clear();
      for (const FrameRecord* f : lit) {
        for (const LightInfo& light : lights) {
          if (light.channel != f->light || !light.nominal_position) continue;
          Eigen::Vector3d sum = Eigen::Vector3d::Zero();
          for (const Eigen::Vector3d& center : mirror_centers) sum += (*light.nominal_position - center).normalized();
          options.nominal_directions.push_back(sum.normalized());
        }
      }
      if (options.nominal_directions.size() != lit.size()) options.nominal_directions.clear();
      M23_ASSIGN_OR_RETURN(result, CalibrateLightsWithSpheres(frames, load, ambient, intrinsics, result.spheres,
                                                              options, highlight_frames));
    }
    const fs::path view_dir = calib / view.name;
    Status written = WriteLightCalibration(view_dir, result);
    if (!written.ok()) log->warn("view {}: {}", view.name, written.message());
    if (view.index == 0 && written.ok()) {
      M23_RETURN_IF_ERROR(WriteLightCalibration(calib, result));
    }
    ViewCalibration vc;
    vc.view = view.name;
    const fs::path truth = session.dir() / "truth" / "scene.json";
    if (fs::exists(truth)) {
      auto errors =
          CompareWithTruth(result, truth, session.dir() / "truth" / "views" / ViewDirName(view.index) / "lights.json");
      if (errors.ok()) {
        vc.truth_errors = *errors;
      } else {
        out.warnings.push_back(errors.status().message());
      }
    }
    for (const std::string& w : result.warnings) out.warnings.push_back(view.name + ": " + w);
    vc.result = std::move(result);
    out.views.push_back(std::move(vc));
  }
  // The rig does not move between views: the same light should come out the same (a hand-held
  // flash is somewhere else for every exposure).
  const bool handheld = rig.light_mode == LightKind::kHandheld;
  for (size_t v = 1; v < out.views.size() && !handheld; ++v) {
    for (const CalibratedLight& a : out.views[v].result.lights) {
      for (const CalibratedLight& b : out.views[0].result.lights) {
        if (a.channel == b.channel && a.usable && b.usable &&
            AngleBetweenDeg(a.direction, b.direction) > rig.spheres.disagreement_warn_deg) {
          out.warnings.push_back("light " + std::to_string(a.channel) + ": views " + out.views[0].view + " and " +
                                 out.views[v].view + " disagree by " +
                                 std::to_string(AngleBetweenDeg(a.direction, b.direction)) +
                                 " degrees (did a sphere move?)");
        }
      }
    }
  }
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  out.message = out.usable() ? "calibrated " + std::to_string(out.views.size()) + " view(s)"
                             : "some views could not be calibrated (see " + (failed_dir / "calibration.json").string() +
                                   "; " + final_dir.string() + " left as it was)";
  M23_RETURN_IF_ERROR(WriteJsonFile(calib / "calibration.json", out.ToJson()));
  M23_RETURN_IF_ERROR(out.usable() ? staged.Commit() : staged.CommitAs(failed_dir));
  return out;
}

}  // namespace m23
