#include "capture/camera_command.h"

#include <algorithm>
#include <chrono>

#include "core/file_util.h"
#include "core/json.h"

namespace m23 {
namespace fs = std::filesystem;

namespace {

Json SettingJson(const SettingInfo& s) {
  return Json{{"name", s.name},   {"widget", s.widget},   {"label", s.label},
              {"value", s.value}, {"choices", s.choices}, {"read_only", s.read_only}};
}

void PrintSetting(const SettingInfo& s, std::ostream& out) {
  out << s.name << " (" << s.widget << ") = " << s.value << (s.read_only ? "  [read-only]" : "") << "\n";
  if (!s.choices.empty()) {
    out << "  choices:";
    for (const std::string& c : s.choices) out << " '" << c << "'";
    out << "\n";
  }
}

// `repeat` live-view frames into one file, each written aside and renamed over the last.
Status WritePreviews(const CameraCommand& command, Camera* camera, std::ostream& out) {
  Json frames = Json::array();
  const auto start = std::chrono::steady_clock::now();
  for (int i = 1; i <= command.repeat; ++i) {
    const auto frame_start = std::chrono::steady_clock::now();
    M23_ASSIGN_OR_RETURN(const std::string jpeg, camera->CapturePreview());
    M23_RETURN_IF_ERROR(WriteFileAtomic(command.out_dir, jpeg));
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - frame_start).count();
    if (command.json) {
      frames.push_back({{"frame", i}, {"bytes", jpeg.size()}, {"ms", ms}});
    } else {
      out << "preview " << i << "/" << command.repeat << ": " << command.out_dir.string() << " (" << jpeg.size()
          << " bytes, " << static_cast<int>(ms + 0.5) << " ms)\n"
          << std::flush;
    }
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (command.json) {
    out << DumpJson(Json{{"path", command.out_dir.string()},
                         {"frames", frames},
                         {"frames_per_second", command.repeat / std::max(seconds, 1e-9)}},
                    2)
        << "\n";
  }
  return Status::Ok();
}

// The frames, then the camera leaves live view, also when a frame failed (the first error is the
// one returned).
Status RunPreview(const CameraCommand& command, Camera* camera, std::ostream& out) {
  const Status frames = WritePreviews(command, camera, out);
  const Status end = camera->EndPreview();
  return frames.ok() ? end : frames;
}

}  // namespace

Status RunCameraCommand(const CameraCommand& command, const CameraOptions& rig_options, std::ostream& out) {
  CameraOptions options = rig_options;
  if (command.use_virtual) {
    M23_RETURN_IF_ERROR(EnsureDirectory(command.virtual_root / "queue"));
    const std::string port = "disk:" + fs::absolute(command.virtual_root).lexically_normal().string();
    options.driver = "gphoto2";
    if (options.camlibs_dir.empty()) options.camlibs_dir = VirtualCamlibsDir();
    options.extra_ports.push_back(port);
    options.model = "merge23d Virtual DSLR";
    options.port = port;
  }
  const std::string& action = command.action;
  if (action == "list") {
    M23_ASSIGN_OR_RETURN(std::vector<CameraInfo> cameras, DetectCameras(options));
    if (command.json) {
      Json list = Json::array();
      for (const CameraInfo& c : cameras) list.push_back({{"model", c.model}, {"port", c.port}});
      out << DumpJson(list, 2) << "\n";
    } else {
      if (cameras.empty()) out << "no camera detected\n";
      for (const CameraInfo& c : cameras) out << c.model << "\t" << c.port << "\n";
    }
    return Status::Ok();
  }
  if (action != "summary" && action != "get" && action != "set" && action != "capture" && action != "preview") {
    return InvalidInput("rig camera: unknown action '" + action +
                        "' (expected list, summary, get, set, capture or preview)");
  }
  if (action == "preview" && command.out_dir.empty()) {
    return InvalidInput("rig camera preview: --out FILE is required (e.g. --out preview.jpg)");
  }
  if (action == "preview" && command.repeat < 1) {
    return InvalidInput("rig camera preview: --repeat must be at least 1, got " + std::to_string(command.repeat));
  }
  if ((action == "get" || action == "set") && command.argument.empty()) {
    return InvalidInput("rig camera " + action + ": missing " + (action == "get" ? "NAME" : "NAME=VALUE"));
  }
  if (action == "capture" && command.out_dir.empty()) return InvalidInput("rig camera capture: --out DIR is required");
  std::string set_name, set_value;
  if (action == "set") {
    const size_t eq = command.argument.find('=');
    if (eq == std::string::npos || eq == 0) {
      return InvalidInput("rig camera set: expected NAME=VALUE, got '" + command.argument + "'");
    }
    set_name = command.argument.substr(0, eq);
    set_value = command.argument.substr(eq + 1);
  }
  M23_ASSIGN_OR_RETURN(std::unique_ptr<Camera> camera, OpenCamera(options));
  if (action == "summary") {
    M23_ASSIGN_OR_RETURN(std::string summary, camera->Summary());
    M23_ASSIGN_OR_RETURN(std::vector<SettingInfo> settings, camera->ListSettings());
    if (command.json) {
      Json s = Json::array();
      for (const SettingInfo& setting : settings) s.push_back(SettingJson(setting));
      out << DumpJson(Json{{"model", camera->info().model},
                           {"port", camera->info().port},
                           {"summary", summary},
                           {"settings", s}},
                      2)
          << "\n";
    } else {
      out << camera->info().model << " on " << camera->info().port << "\n" << summary << "\n";
      for (const SettingInfo& setting : settings) PrintSetting(setting, out);
    }
    return Status::Ok();
  }
  if (action == "get") {
    M23_ASSIGN_OR_RETURN(SettingInfo setting, camera->GetSetting(command.argument));
    if (command.json) {
      out << DumpJson(SettingJson(setting), 2) << "\n";
    } else {
      PrintSetting(setting, out);
    }
    return Status::Ok();
  }
  if (action == "set") {
    M23_RETURN_IF_ERROR(camera->SetSetting(set_name, set_value));
    M23_ASSIGN_OR_RETURN(SettingInfo setting, camera->GetSetting(set_name));
    if (command.json) {
      out << DumpJson(SettingJson(setting), 2) << "\n";
    } else {
      out << setting.name << " = " << setting.value << "\n";
    }
    return Status::Ok();
  }
  if (action == "preview") return RunPreview(command, camera.get(), out);
  CaptureRequest request;
  request.out_dir = command.out_dir;
  request.use_trigger = command.use_trigger;
  request.delete_from_camera = !command.keep_on_camera;
  M23_ASSIGN_OR_RETURN(CaptureResult result, camera->Capture(request));
  if (command.json) {
    Json files = Json::array();
    for (const CapturedFile& f : result.files) {
      files.push_back({{"path", f.path.string()},
                       {"camera_path", f.camera_folder + "/" + f.camera_name},
                       {"size_bytes", f.size_bytes},
                       {"sha256", f.sha256}});
    }
    out << DumpJson(Json{{"files", files},
                         {"capture_ms", result.capture_ms},
                         {"download_ms", result.download_ms},
                         {"busy_retries", result.busy_retries},
                         {"reinits", result.reinits}},
                    2)
        << "\n";
  } else {
    for (const CapturedFile& f : result.files)
      out << f.path.string() << "\t" << f.size_bytes << "\t" << f.sha256 << "\n";
  }
  return Status::Ok();
}

}  // namespace m23
