// merge23d calibrate: the lights of a stored session from its spheres; merge23d calibrate-camera:
// intrinsics from chessboard photographs.
#include <fmt/format.h>

#include <iostream>

#include "apps/command.h"
#include "capture/calibration/camera_calibration.h"
#include "capture/rig_config.h"
#include "capture/session/session.h"
#include "capture/session_calibration.h"
#include "core/file_util.h"
#include "image/decode.h"

namespace m23::apps {
namespace {

struct CalibrateArgs {
  std::string session;
  std::string rig;  // default: the session's rig.toml
  bool json = false;
};

Status RunCalibrate(const CalibrateArgs& args) {
  M23_ASSIGN_OR_RETURN(const Session session, LoadSession(args.session));
  const std::filesystem::path rig_file =
      args.rig.empty() ? session.dir() / "rig.toml" : std::filesystem::path(args.rig);
  M23_ASSIGN_OR_RETURN(const RigConfig rig, LoadRigConfig(rig_file));
  M23_ASSIGN_OR_RETURN(const SessionCalibrationResult result, CalibrateSession(session, rig));
  if (args.json) {
    PrintJson(DumpJson(result.ToJson()));
  } else {
    for (const ViewCalibration& v : result.views) {
      std::cout << v.view << ": " << v.result.message << "\n";
      if (!v.truth_errors.is_null()) {
        const Json& e = v.truth_errors;
        std::cout << fmt::format(
            "  against the truth: direction error mean {:.3f} deg, max {:.3f} deg; intensity error mean {:.2f}%, max "
            "{:.2f}%\n",
            e["direction_error_deg"]["mean"].get<double>(), e["direction_error_deg"]["max"].get<double>(),
            100 * e["intensity_error"]["mean_abs"].get<double>(), 100 * e["intensity_error"]["max_abs"].get<double>());
        if (e["position_error"]["count"].get<int>() > 0) {
          std::cout << fmt::format("  positions (two mirrors): error mean {:.2f}%, max {:.2f}% of the distance\n",
                                   100 * e["position_error"]["mean"].get<double>(),
                                   100 * e["position_error"]["max"].get<double>());
        }
      }
    }
    for (const std::string& w : result.warnings) std::cout << "warning: " << w << "\n";
    std::cout << result.message << "; written under " << (session.dir() / "calib").string() << "\n";
  }
  return result.usable() ? Status::Ok() : Failed(result.message);
}

struct CameraArgs {
  std::vector<std::string> images;
  std::string pattern = "9x6";
  double square_mm = 25;
  std::string out;
};

Status RunCalibrateCamera(const CameraArgs& args) {
  int cols = 0, rows = 0;
  if (std::sscanf(args.pattern.c_str(), "%dx%d", &cols, &rows) != 2 || cols < 2 || rows < 2) {
    return InvalidInput("--pattern: expected inner corners as COLSxROWS, e.g. 9x6, got '" + args.pattern + "'");
  }
  if (!(args.square_mm > 0)) return InvalidInput("--square-mm: expected > 0");
  std::vector<cv::Mat> images;
  for (const std::string& path : args.images) {
    M23_ASSIGN_OR_RETURN(DecodedImage decoded, DecodeImage(path));
    images.push_back(decoded.image);
  }
  M23_ASSIGN_OR_RETURN(const CameraCalibrationResult result,
                       CalibrateCameraFromChessboards(images, cols, rows, args.square_mm / 1000.0));
  if (!result.usable()) return InvalidInput("calibrate-camera: " + result.message);
  const Json json = {{"intrinsics", CameraIntrinsicsToJson(result.intrinsics)},
                     {"rms_reprojection_px", result.rms_reprojection_px},
                     {"images_used", result.images_used},
                     {"message", result.message}};
  if (!args.out.empty()) M23_RETURN_IF_ERROR(WriteJsonFile(args.out, json));
  std::cout << DumpJson(json, 2) << "\n";
  return Status::Ok();
}

}  // namespace

void RegisterCalibrate(CLI::App& app, Runner* run) {
  auto args = std::make_shared<CalibrateArgs>();
  CLI::App* cmd = app.add_subcommand(
      "calibrate", "Calibrate a session's lights from its mirror and matte spheres (writes SESSION/calib/)");
  cmd->add_option("session", args->session, "the session folder")->required();
  cmd->add_option("--rig", args->rig, "rig profile (default: the session's rig.toml)");
  cmd->add_flag("--json", args->json, "print JSON");
  cmd->callback([run, args] { *run = [args] { return RunCalibrate(*args); }; });

  auto cam = std::make_shared<CameraArgs>();
  CLI::App* c = app.add_subcommand("calibrate-camera", "Camera intrinsics from chessboard photographs (OpenCV)");
  c->add_option("images", cam->images, "chessboard images (any decodable format)")->required();
  c->add_option("--pattern", cam->pattern, "inner corners, COLSxROWS")->capture_default_str();
  c->add_option("--square-mm", cam->square_mm, "square size, mm")->capture_default_str();
  c->add_option("--out", cam->out, "write the intrinsics JSON here");
  c->callback([run, cam] { *run = [cam] { return RunCalibrateCamera(*cam); }; });
}

}  // namespace m23::apps
