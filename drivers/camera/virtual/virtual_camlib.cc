// The virtual camera: a libgphoto2 camera library ("camlib") that presents a tethered DSLR.
//
// libgphoto2 loads it like any camlib when CAMLIBS names the directory holding this .so. It works
// on a "disk:<root>" port: libgphoto2's disk iolib opens such a port without hardware, and the
// port path tells the camera its root directory:
//   <root>/queue/        shots to hand out (QueueDirSource; the test chart when empty), or
//   <root>/render_command  a command line that renders each shot (CommandSource), when present;
//   <root>/camera.conf   optional "key value" lines: vendor canon|nikon, capture_ms N;
//   <root>/control       faults to inject, "name count [ms]" per line, consumed as they fire;
//   <root>/card/         the memory card (gphoto2 folder /DCIM/100M23VC);
//   <root>/settings, <root>/counter  state kept across re-initialisation, like a real body;
//   <root>/log           one line per operation, for tests.
// docs/camera.md describes the interface. Only libgphoto2's public camlib API is used.
#include <gphoto2/gphoto2-library.h>
#include <gphoto2/gphoto2-port-log.h>
#include <gphoto2/gphoto2-result.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "core/file_names.h"
#include "drivers/camera/virtual/shot_source.h"

namespace fs = std::filesystem;
using m23::vcam::Shot;
using m23::vcam::ShotRequest;
using m23::vcam::ShotSource;

namespace {

constexpr const char* kModel = "merge23d Virtual DSLR";
constexpr const char* kFolder = "/DCIM/100M23VC";
constexpr int kChunkBytes = 64 * 1024;

// Widget names and the values the body offers. `vendor nikon` renames two of them, as a Nikon
// body would (f-number, imagequality), so the driver's name mapping is exercised.
struct WidgetSpec {
  const char* canon_name;
  const char* nikon_name;
  const char* label;
  const char* section;
  std::vector<std::string> choices;
  const char* default_value;
};

const std::vector<WidgetSpec>& Widgets() {
  static const std::vector<WidgetSpec> kWidgets = {
      {"capturetarget", "capturetarget", "Capture Target", "settings", {"Internal RAM", "Memory card"}, "Internal RAM"},
      {"iso", "iso", "ISO Speed", "imgsettings", {"100", "200", "400", "800", "1600", "3200"}, "100"},
      {"imageformat",
       "imagequality",
       "Image Format",
       "imgsettings",
       {"RAW", "Large Fine JPEG", "RAW + Large Fine JPEG"},
       "RAW + Large Fine JPEG"},
      {"shutterspeed",
       "shutterspeed",
       "Shutter Speed",
       "capturesettings",
       {"1/8000", "1/4000", "1/2000", "1/1000", "1/500", "1/250", "1/125", "1/60", "1/30", "1/15", "1/8", "1/4", "1/2",
        "1", "2", "4"},
       "1/60"},
      {"aperture", "f-number", "Aperture", "capturesettings", {"2.8", "4", "5.6", "8", "11", "16", "22"}, "8"},
  };
  return kWidgets;
}

struct Event {
  CameraEventType type;
  std::string name;  // file name for FILE_ADDED
};

}  // namespace

struct _CameraPrivateLibrary {
  fs::path root;
  bool nikon = false;
  int capture_ms = 0;
  bool disconnected = false;
  bool live_view = false;                       // after capture_preview, until viewfinder = 0
  std::map<std::string, std::string> settings;  // by canonical (Canon) widget name
  std::deque<Event> events;
  std::unique_ptr<ShotSource> source;
};

namespace {

std::string WidgetName(const CameraPrivateLibrary* pl, const WidgetSpec& spec) {
  return pl->nikon ? spec.nikon_name : spec.canon_name;
}

void Log(const CameraPrivateLibrary* pl, const std::string& line) {
  std::ofstream(pl->root / "log", std::ios::app) << line << "\n";
}

std::map<std::string, std::string> ReadKeyValues(const fs::path& path) {
  std::map<std::string, std::string> out;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    const size_t space = line.find(' ');
    if (line.empty() || line[0] == '#' || space == std::string::npos) continue;
    out[line.substr(0, space)] = line.substr(space + 1);
  }
  return out;
}

void WriteKeyValues(const fs::path& path, const std::map<std::string, std::string>& values) {
  const fs::path temp = path.string() + ".tmp";
  {
    std::ofstream out(temp, std::ios::trunc);
    for (const auto& [k, v] : values) out << k << " " << v << "\n";
  }
  std::error_code ec;
  fs::rename(temp, path, ec);
}

// Takes one occurrence of fault `name` from <root>/control; `*ms` gets its optional parameter.
bool TakeFault(const CameraPrivateLibrary* pl, const std::string& name, int* ms = nullptr) {
  const fs::path control = pl->root / "control";
  std::map<std::string, std::string> faults = ReadKeyValues(control);
  auto it = faults.find(name);
  if (it == faults.end()) return false;
  std::istringstream fields(it->second);
  int count = 0, param = -1;
  fields >> count >> param;
  if (count <= 0) return false;
  if (ms) *ms = param;
  if (count == 1) {
    faults.erase(it);
  } else {
    it->second = std::to_string(count - 1) + (param >= 0 ? " " + std::to_string(param) : "");
  }
  WriteKeyValues(control, faults);
  Log(pl, "fault " + name);
  return true;
}

// Sleeps `ms`, returning GP_ERROR_CANCEL early when the front end cancels through the context.
int Wait(GPContext* context, int ms) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(ms);
  while (std::chrono::steady_clock::now() < end) {
    if (gp_context_cancel(context) == GP_CONTEXT_FEEDBACK_CANCEL) return GP_ERROR_CANCEL;
    std::this_thread::sleep_for(std::chrono::milliseconds(std::min(5, ms)));
  }
  return GP_OK;
}

// Every operation starts here: a disconnected body answers nothing; injected faults fire.
int Begin(Camera* camera, GPContext* context, const char* op, bool may_hang) {
  CameraPrivateLibrary* pl = camera->pl;
  Log(pl, std::string("op ") + op);
  if (pl->disconnected) return GP_ERROR_IO_USB_FIND;
  if (TakeFault(pl, "disconnect")) {
    pl->disconnected = true;
    return GP_ERROR_IO_USB_FIND;
  }
  if (TakeFault(pl, "busy")) return GP_ERROR_CAMERA_BUSY;
  if (TakeFault(pl, "io_error")) return GP_ERROR_IO;
  int ms = -1;
  if (may_hang && TakeFault(pl, "timeout", &ms)) {
    const int r = Wait(context, ms >= 0 ? ms : 600000);
    return r == GP_OK ? GP_ERROR_TIMEOUT : r;
  }
  return GP_OK;
}

#define VC_CHECK(expr)         \
  do {                         \
    const int r_ = (expr);     \
    if (r_ < GP_OK) return r_; \
  } while (0)

const char* Mime(const fs::path& name) {
  const std::string ext = m23::LowerExtension(name);
  if (ext == ".jpg" || ext == ".jpeg") return GP_MIME_JPEG;
  if (ext == ".cr2") return GP_MIME_CR2;
  if (ext == ".nef") return GP_MIME_NEF;
  if (ext == ".arw") return GP_MIME_ARW;
  if (ext == ".tif" || ext == ".tiff") return GP_MIME_TIFF;
  if (ext == ".png") return GP_MIME_PNG;
  return GP_MIME_RAW;
}

fs::path CardPath(const CameraPrivateLibrary* pl, const char* folder, const char* name) {
  if (std::strcmp(folder, kFolder) != 0) return {};
  return pl->root / "card" / name;
}

// The source's files for exposure `number` under the settings in force (a preview: one JPEG).
int NextShot(CameraPrivateLibrary* pl, GPContext* context, int number, bool preview, Shot* shot) {
  ShotRequest request;
  request.shot_number = number;
  for (const WidgetSpec& spec : Widgets()) request.settings[WidgetName(pl, spec)] = pl->settings[spec.canon_name];
  const std::string& format = pl->settings["imageformat"];
  request.want_raw = !preview && format.find("RAW") != std::string::npos;
  request.want_jpeg = preview || format.find("JPEG") != std::string::npos;
  request.preview = preview;
  std::string error;
  if (!pl->source->Next(request, pl->root / "scratch", shot, &error)) {
    gp_context_error(context, "virtual camera: %s%s", preview ? "preview: " : "", error.c_str());
    Log(pl, "error " + error);
    return GP_ERROR_CAMERA_ERROR;
  }
  return GP_OK;
}

// Takes one exposure: files from the source moved onto the card under the body's own names.
int TakeShot(Camera* camera, GPContext* context, std::vector<std::string>* names) {
  CameraPrivateLibrary* pl = camera->pl;
  if (pl->capture_ms > 0) VC_CHECK(Wait(context, pl->capture_ms));
  const fs::path counter_path = pl->root / "counter";
  std::map<std::string, std::string> counter = ReadKeyValues(counter_path);
  const int number = (counter.count("next") ? std::atoi(counter["next"].c_str()) : 1);
  Shot shot;
  VC_CHECK(NextShot(pl, context, number, false, &shot));
  char stem[32];
  std::snprintf(stem, sizeof stem, "IMG_%04d", number % 10000);
  std::error_code ec;
  fs::create_directories(pl->root / "card", ec);
  for (const fs::path& file : shot.files) {
    std::string ext = file.extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::toupper(c); });
    const std::string name = stem + ext;
    fs::rename(file, pl->root / "card" / name, ec);
    if (ec) {
      fs::copy_file(file, pl->root / "card" / name, fs::copy_options::overwrite_existing, ec);
      fs::remove(file, ec);
    }
    if (ec) return GP_ERROR_OS_FAILURE;
    VC_CHECK(gp_filesystem_append(camera->fs, kFolder, name.c_str(), context));
    names->push_back(name);
  }
  counter["next"] = std::to_string(number + 1);
  WriteKeyValues(counter_path, counter);
  Log(pl, "shot " + std::to_string(number) + " files " + std::to_string(names->size()));
  return GP_OK;
}

int Capture(Camera* camera, CameraCaptureType type, CameraFilePath* path, GPContext* context) {
  if (type != GP_CAPTURE_IMAGE) return GP_ERROR_NOT_SUPPORTED;
  VC_CHECK(Begin(camera, context, "capture", true));
  std::vector<std::string> names;
  VC_CHECK(TakeShot(camera, context, &names));
  // Like a PTP body shooting RAW + JPEG: the call returns the first file; the others arrive as
  // FILE_ADDED events, then CAPTURE_COMPLETE.
  std::snprintf(path->folder, sizeof path->folder, "%s", kFolder);
  std::snprintf(path->name, sizeof path->name, "%s", names.front().c_str());
  for (size_t i = 1; i < names.size(); ++i) camera->pl->events.push_back({GP_EVENT_FILE_ADDED, names[i]});
  camera->pl->events.push_back({GP_EVENT_CAPTURE_COMPLETE, ""});
  return GP_OK;
}

// A live-view frame: one JPEG from the source (the render command's view of the scene now, or the
// test chart), handed over in memory; nothing reaches the card, the shot counter stays.
int CapturePreview(Camera* camera, CameraFile* file, GPContext* context) {
  VC_CHECK(Begin(camera, context, "capture_preview", true));
  CameraPrivateLibrary* pl = camera->pl;
  const fs::path counter_path = pl->root / "counter";
  std::map<std::string, std::string> counter = ReadKeyValues(counter_path);
  const int number = counter.count("next_preview") ? std::atoi(counter["next_preview"].c_str()) : 1;
  Shot shot;
  VC_CHECK(NextShot(pl, context, number, true, &shot));
  std::ifstream in(shot.files.front(), std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::error_code ec;
  for (const fs::path& f : shot.files) fs::remove(f, ec);
  if (bytes.empty()) return GP_ERROR_CORRUPTED_DATA;
  VC_CHECK(gp_file_set_mime_type(file, GP_MIME_JPEG));
  VC_CHECK(gp_file_append(file, bytes.data(), static_cast<unsigned long>(bytes.size())));
  pl->live_view = true;
  counter["next_preview"] = std::to_string(number + 1);
  WriteKeyValues(counter_path, counter);
  Log(pl, "preview " + std::to_string(number) + " bytes " + std::to_string(bytes.size()));
  return GP_OK;
}

int TriggerCapture(Camera* camera, GPContext* context) {
  VC_CHECK(Begin(camera, context, "trigger_capture", true));
  std::vector<std::string> names;
  VC_CHECK(TakeShot(camera, context, &names));
  for (const std::string& name : names) camera->pl->events.push_back({GP_EVENT_FILE_ADDED, name});
  camera->pl->events.push_back({GP_EVENT_CAPTURE_COMPLETE, ""});
  return GP_OK;
}

int WaitForEvent(Camera* camera, int timeout_ms, CameraEventType* type, void** data, GPContext* context) {
  CameraPrivateLibrary* pl = camera->pl;
  *data = nullptr;
  if (pl->disconnected) return GP_ERROR_IO_USB_FIND;
  if (pl->events.empty()) {
    VC_CHECK(Wait(context, timeout_ms));
    *type = GP_EVENT_TIMEOUT;
    return GP_OK;
  }
  const Event event = pl->events.front();
  pl->events.pop_front();
  *type = event.type;
  if (event.type == GP_EVENT_FILE_ADDED) {
    auto* path = static_cast<CameraFilePath*>(std::calloc(1, sizeof(CameraFilePath)));  // freed by the caller
    std::snprintf(path->folder, sizeof path->folder, "%s", kFolder);
    std::snprintf(path->name, sizeof path->name, "%s", event.name.c_str());
    *data = path;
  }
  return GP_OK;
}

int GetConfig(Camera* camera, CameraWidget** window, GPContext* context) {
  VC_CHECK(Begin(camera, context, "get_config", false));
  CameraPrivateLibrary* pl = camera->pl;
  gp_widget_new(GP_WIDGET_WINDOW, "Camera and Software Configuration", window);
  gp_widget_set_name(*window, "main");
  std::map<std::string, CameraWidget*> sections;
  for (const char* name : {"actions", "settings", "imgsettings", "capturesettings", "status"}) {
    CameraWidget* section = nullptr;
    gp_widget_new(GP_WIDGET_SECTION, name, &section);
    gp_widget_set_name(section, name);
    gp_widget_append(*window, section);
    sections[name] = section;
  }
  for (const WidgetSpec& spec : Widgets()) {
    CameraWidget* w = nullptr;
    gp_widget_new(GP_WIDGET_RADIO, spec.label, &w);
    gp_widget_set_name(w, WidgetName(pl, spec).c_str());
    for (const std::string& choice : spec.choices) gp_widget_add_choice(w, choice.c_str());
    gp_widget_set_value(w, pl->settings[spec.canon_name].c_str());
    gp_widget_append(sections[spec.section], w);
  }
  // Live view, as a Canon EOS shows it: on after a preview, off when the front end sets it to 0.
  CameraWidget* viewfinder = nullptr;
  gp_widget_new(GP_WIDGET_TOGGLE, "Canon EOS Viewfinder", &viewfinder);
  gp_widget_set_name(viewfinder, "viewfinder");
  const int live = pl->live_view ? 1 : 0;
  gp_widget_set_value(viewfinder, &live);
  gp_widget_append(sections["actions"], viewfinder);
  CameraWidget* serial = nullptr;
  gp_widget_new(GP_WIDGET_TEXT, "Serial Number", &serial);
  gp_widget_set_name(serial, "serialnumber");
  gp_widget_set_value(serial, "M23VCAM0001");
  gp_widget_set_readonly(serial, 1);
  gp_widget_append(sections["status"], serial);
  return GP_OK;
}

int SetConfig(Camera* camera, CameraWidget* window, GPContext* context) {
  VC_CHECK(Begin(camera, context, "set_config", false));
  CameraPrivateLibrary* pl = camera->pl;
  for (const WidgetSpec& spec : Widgets()) {
    CameraWidget* w = nullptr;
    if (gp_widget_get_child_by_name(window, WidgetName(pl, spec).c_str(), &w) < GP_OK) continue;
    if (!gp_widget_changed(w)) continue;
    const char* value = nullptr;
    VC_CHECK(gp_widget_get_value(w, &value));
    if (!value || std::find(spec.choices.begin(), spec.choices.end(), value) == spec.choices.end()) {
      gp_context_error(context, "virtual camera: %s does not offer '%s'", spec.canon_name, value ? value : "");
      return GP_ERROR_BAD_PARAMETERS;
    }
    pl->settings[spec.canon_name] = value;
    Log(pl, std::string("set ") + spec.canon_name + " " + value);
  }
  CameraWidget* viewfinder = nullptr;
  if (gp_widget_get_child_by_name(window, "viewfinder", &viewfinder) >= GP_OK && gp_widget_changed(viewfinder)) {
    int live = 0;
    VC_CHECK(gp_widget_get_value(viewfinder, &live));
    pl->live_view = live != 0;
    Log(pl, std::string("set viewfinder ") + (pl->live_view ? "1" : "0"));
  }
  WriteKeyValues(pl->root / "settings", pl->settings);
  return GP_OK;
}

int Summary(Camera* camera, CameraText* text, GPContext*) {
  CameraPrivateLibrary* pl = camera->pl;
  if (pl->disconnected) return GP_ERROR_IO_USB_FIND;
  std::string s = std::string("Model: ") + kModel + "\nRoot: " + pl->root.string() + "\n";
  for (const auto& [k, v] : pl->settings) s += k + ": " + v + "\n";
  std::snprintf(text->text, sizeof text->text, "%s", s.c_str());
  return GP_OK;
}

int About(Camera*, CameraText* text, GPContext*) {
  std::snprintf(text->text, sizeof text->text, "merge23d virtual camera for tests (docs/camera.md).");
  return GP_OK;
}

int Exit(Camera* camera, GPContext*) {
  delete camera->pl;
  camera->pl = nullptr;
  return GP_OK;
}

int FolderList(CameraFilesystem*, const char* folder, CameraList* list, void*, GPContext*) {
  if (std::strcmp(folder, "/") == 0) return gp_list_append(list, "DCIM", nullptr);
  if (std::strcmp(folder, "/DCIM") == 0) return gp_list_append(list, "100M23VC", nullptr);
  return GP_OK;
}

int FileList(CameraFilesystem*, const char* folder, CameraList* list, void* data, GPContext*) {
  auto* camera = static_cast<Camera*>(data);
  if (camera->pl->disconnected) return GP_ERROR_IO_USB_FIND;
  if (std::strcmp(folder, kFolder) != 0) return GP_OK;
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(camera->pl->root / "card", ec))
    if (entry.is_regular_file()) names.push_back(entry.path().filename().string());
  std::sort(names.begin(), names.end());
  for (const std::string& name : names) VC_CHECK(gp_list_append(list, name.c_str(), nullptr));
  return GP_OK;
}

int GetInfo(CameraFilesystem*, const char* folder, const char* name, CameraFileInfo* info, void* data, GPContext*) {
  auto* camera = static_cast<Camera*>(data);
  if (camera->pl->disconnected) return GP_ERROR_IO_USB_FIND;
  const fs::path path = CardPath(camera->pl, folder, name);
  std::error_code ec;
  const uintmax_t size = path.empty() ? 0 : fs::file_size(path, ec);
  if (path.empty() || ec) return GP_ERROR_FILE_NOT_FOUND;
  std::memset(info, 0, sizeof *info);
  info->file.fields = static_cast<CameraFileInfoFields>(GP_FILE_INFO_SIZE | GP_FILE_INFO_TYPE);
  info->file.size = size;
  std::snprintf(info->file.type, sizeof info->file.type, "%s", Mime(path));
  return GP_OK;
}

int GetFile(CameraFilesystem*, const char* folder, const char* name, CameraFileType type, CameraFile* file, void* data,
            GPContext* context) {
  auto* camera = static_cast<Camera*>(data);
  if (type != GP_FILE_TYPE_NORMAL) return GP_ERROR_NOT_SUPPORTED;
  VC_CHECK(Begin(camera, context, "get_file", true));
  const fs::path path = CardPath(camera->pl, folder, name);
  std::ifstream in(path, std::ios::binary);
  if (path.empty() || !in) return GP_ERROR_FILE_NOT_FOUND;
  std::error_code ec;
  uintmax_t remaining = fs::file_size(path, ec);
  if (TakeFault(camera->pl, "corrupt")) remaining /= 2;  // a transfer cut short
  const bool garble = TakeFault(camera->pl, "garble");   // bytes damaged in transfer
  std::vector<char> buffer(kChunkBytes);
  bool first = true;
  while (remaining > 0) {
    const auto n = static_cast<std::streamsize>(std::min<uintmax_t>(remaining, buffer.size()));
    if (!in.read(buffer.data(), n)) return GP_ERROR_IO_READ;
    if (garble && first)
      for (int i = 0; i < std::min<int>(16, static_cast<int>(n)); ++i) buffer[i] = static_cast<char>(~buffer[i]);
    first = false;
    VC_CHECK(gp_file_append(file, buffer.data(), static_cast<unsigned long>(n)));
    remaining -= static_cast<uintmax_t>(n);
    if (gp_context_cancel(context) == GP_CONTEXT_FEEDBACK_CANCEL) return GP_ERROR_CANCEL;
  }
  VC_CHECK(gp_file_set_mime_type(file, Mime(path)));
  return GP_OK;
}

int DeleteFile(CameraFilesystem*, const char* folder, const char* name, void* data, GPContext* context) {
  auto* camera = static_cast<Camera*>(data);
  VC_CHECK(Begin(camera, context, "delete_file", false));
  const fs::path path = CardPath(camera->pl, folder, name);
  std::error_code ec;
  if (path.empty() || !fs::remove(path, ec)) return GP_ERROR_FILE_NOT_FOUND;
  return GP_OK;
}

CameraFilesystemFuncs kFilesystemFuncs = [] {
  CameraFilesystemFuncs f;
  std::memset(&f, 0, sizeof f);
  f.file_list_func = FileList;
  f.folder_list_func = FolderList;
  f.get_info_func = GetInfo;
  f.get_file_func = GetFile;
  f.del_file_func = DeleteFile;
  return f;
}();

}  // namespace

#define VC_EXPORT __attribute__((visibility("default")))

extern "C" {

VC_EXPORT int camera_id(CameraText* id) {
  std::snprintf(id->text, sizeof id->text, "m23vcam");
  return GP_OK;
}

VC_EXPORT int camera_abilities(CameraAbilitiesList* list) {
  CameraAbilities a;
  std::memset(&a, 0, sizeof a);
  std::snprintf(a.model, sizeof a.model, "%s", kModel);
  a.status = GP_DRIVER_STATUS_TESTING;
  a.port = GP_PORT_DISK;
  a.operations = static_cast<CameraOperation>(GP_OPERATION_CAPTURE_IMAGE | GP_OPERATION_CAPTURE_PREVIEW |
                                              GP_OPERATION_CONFIG | GP_OPERATION_TRIGGER_CAPTURE);
  a.file_operations = GP_FILE_OPERATION_DELETE;
  a.folder_operations = GP_FOLDER_OPERATION_NONE;
  a.device_type = GP_DEVICE_STILL_CAMERA;
  return gp_abilities_list_append(list, a);
}

VC_EXPORT int camera_init(Camera* camera, GPContext* context) {
  GPPortInfo info;
  VC_CHECK(gp_port_get_info(camera->port, &info));
  char* port_path = nullptr;
  VC_CHECK(gp_port_info_get_path(info, &port_path));
  const std::string path = port_path ? port_path : "";
  if (path.rfind("disk:", 0) != 0 || path.size() <= 5) {
    gp_context_error(context, "virtual camera: port must be disk:<root directory>, got '%s'", path.c_str());
    return GP_ERROR_UNKNOWN_PORT;
  }
  auto pl = std::make_unique<CameraPrivateLibrary>();
  pl->root = path.substr(5);
  std::error_code ec;
  if (!fs::is_directory(pl->root, ec)) {
    gp_context_error(context, "virtual camera: root %s is not a directory", pl->root.c_str());
    return GP_ERROR_IO_USB_FIND;
  }
  Log(pl.get(), "op init");
  if (TakeFault(pl.get(), "init_fail")) return GP_ERROR_IO_USB_FIND;  // still gone after a re-init
  if (TakeFault(pl.get(), "claim")) return GP_ERROR_IO_USB_CLAIM;     // someone else holds the device
  const auto conf = ReadKeyValues(pl->root / "camera.conf");
  if (auto it = conf.find("vendor"); it != conf.end()) pl->nikon = it->second == "nikon";
  if (auto it = conf.find("capture_ms"); it != conf.end()) pl->capture_ms = std::atoi(it->second.c_str());
  for (const WidgetSpec& spec : Widgets()) pl->settings[spec.canon_name] = spec.default_value;
  for (const auto& [k, v] : ReadKeyValues(pl->root / "settings")) pl->settings[k] = v;
  std::ifstream command_file(pl->root / "render_command");
  std::string command;
  if (command_file && std::getline(command_file, command) && !command.empty()) {
    pl->source = m23::vcam::MakeCommandSource(command);
  } else {
    pl->source = m23::vcam::MakeQueueDirSource(pl->root / "queue");
  }
  fs::create_directories(pl->root / "card", ec);

  camera->functions->exit = Exit;
  camera->functions->capture = Capture;
  camera->functions->capture_preview = CapturePreview;
  camera->functions->trigger_capture = TriggerCapture;
  camera->functions->wait_for_event = WaitForEvent;
  camera->functions->get_config = GetConfig;
  camera->functions->set_config = SetConfig;
  camera->functions->summary = Summary;
  camera->functions->about = About;
  camera->pl = pl.release();
  return gp_filesystem_set_funcs(camera->fs, &kFilesystemFuncs, camera);
}

}  // extern "C"
