// The libgphoto2 Camera.
//
// Every libgphoto2 call of a camera runs on that camera's worker thread (libgphoto2 and most
// camlibs are not thread-safe). Each call is bounded by a deadline: the context's cancel
// function answers CANCEL once it has passed, which camlibs check in their loops; a cancelled
// call is reported as kTimeout. Around each call, Call() retries Busy with a doubling back-off,
// and answers a lost link (I/O error, "could not find the USB device") by re-initialising the
// camera, then by a libusb reset of its port's bus/device, then gives up with a clear message.
#include "drivers/camera/internal/gphoto2_camera.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <functional>
#include <future>
#include <mutex>
#include <optional>
#include <thread>

#include "core/file_util.h"
#include "core/hash.h"
#include "core/logging.h"
#include "drivers/camera/file_check.h"
#include "drivers/camera/internal/gphoto2_util.h"
#include "drivers/camera/internal/usb_reset.h"

namespace m23 {
namespace {
namespace fs = std::filesystem;
using namespace m23::gphoto2;
using Clock = std::chrono::steady_clock;

constexpr const char* kMassStorageModel = "Mass Storage Camera";

double MsSince(Clock::time_point start) {
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

// Once per process: libgphoto2's own error log goes to our logger at debug level. Then CAMLIBS,
// which libgphoto2 reads whenever it loads its abilities list (IOLIBS keeps its compiled-in
// default, the system's port libraries, which the virtual camera's disk: port needs).
void PrepareLibgphoto2(const CameraOptions& options) {
  static std::once_flag once;
  std::call_once(once, [] {
    gp_log_add_func(
        GP_LOG_ERROR,
        [](GPLogLevel, const char* domain, const char* text, void*) {
          GetLogger("drivers")->debug("libgphoto2 {}: {}", domain ? domain : "", text ? text : "");
        },
        nullptr);
  });
  if (!options.camlibs_dir.empty()) setenv("CAMLIBS", options.camlibs_dir.c_str(), 1);
}

// One thread that makes every libgphoto2 call of a camera.
class Worker {
 public:
  Worker() : thread_([this] { Loop(); }) {}
  ~Worker() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    cv_.notify_all();
    thread_.join();
  }

  template <typename F>
  auto Run(F f) -> decltype(f()) {
    auto task = std::make_shared<std::packaged_task<decltype(f())()>>(std::move(f));
    auto future = task->get_future();
    {
      std::lock_guard<std::mutex> lock(mutex_);
      tasks_.push_back([task] { (*task)(); });
    }
    cv_.notify_all();
    return future.get();
  }

 private:
  void Loop() {
    for (;;) {
      std::function<void()> task;
      {
        std::unique_lock<std::mutex> lock(mutex_);
        cv_.wait(lock, [this] { return stop_ || !tasks_.empty(); });
        if (tasks_.empty()) return;
        task = std::move(tasks_.front());
        tasks_.pop_front();
      }
      task();
    }
  }

  std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<std::function<void()>> tasks_;
  bool stop_ = false;
  std::thread thread_;  // last: starts after the members it uses
};

// A context whose cancel function enforces a deadline and whose error function keeps the
// camlib's last message (libgphoto2 reports details there, not in the return code).
class DeadlineContext {
 public:
  DeadlineContext() : context_(gp_context_new()) {
    gp_context_set_cancel_func(context_.get(), &DeadlineContext::OnCancel, this);
    gp_context_set_error_func(context_.get(), &DeadlineContext::OnError, this);
  }
  GPContext* get() const { return context_.get(); }

  void Arm(int timeout_ms) {
    deadline_ = Clock::now() + std::chrono::milliseconds(timeout_ms);
    last_error_.clear();
  }
  bool Expired() const { return Clock::now() >= deadline_; }
  const std::string& last_error() const { return last_error_; }

 private:
  static GPContextFeedback OnCancel(GPContext*, void* data) {
    auto* self = static_cast<DeadlineContext*>(data);
    return self->Expired() ? GP_CONTEXT_FEEDBACK_CANCEL : GP_CONTEXT_FEEDBACK_OK;
  }
  static void OnError(GPContext*, const char* text, void* data) {
    auto* self = static_cast<DeadlineContext*>(data);
    if (text) self->last_error_ = text;
    GetLogger("drivers")->debug("gphoto2: {}", text ? text : "");
  }

  ContextPtr context_;
  Clock::time_point deadline_ = Clock::time_point::max();
  std::string last_error_;
};

struct Loaded {
  AbilitiesListPtr abilities;
  PortInfoListPtr ports;
};

// Loads the camlib abilities and the port list. Runs on the calling (or worker) thread.
StatusOr<Loaded> LoadLists(GPContext* context) {
  Loaded out;
  CameraAbilitiesList* abilities = nullptr;
  M23_RETURN_IF_ERROR(GphotoStatus(gp_abilities_list_new(&abilities), "abilities list"));
  out.abilities.reset(abilities);
  M23_RETURN_IF_ERROR(GphotoStatus(gp_abilities_list_load(abilities, context), "load camera libraries"));
  GPPortInfoList* ports = nullptr;
  M23_RETURN_IF_ERROR(GphotoStatus(gp_port_info_list_new(&ports), "port list"));
  out.ports.reset(ports);
  M23_RETURN_IF_ERROR(GphotoStatus(gp_port_info_list_load(ports), "load port libraries"));
  return out;
}

StatusOr<std::vector<CameraInfo>> Detect(const CameraOptions& options, GPContext* context) {
  M23_ASSIGN_OR_RETURN(Loaded lists, LoadLists(context));
  std::vector<CameraInfo> cameras;
  CameraList* raw = nullptr;
  M23_RETURN_IF_ERROR(GphotoStatus(gp_list_new(&raw), "camera list"));
  ListPtr list(raw);
  M23_RETURN_IF_ERROR(
      GphotoStatus(gp_abilities_list_detect(lists.abilities.get(), lists.ports.get(), list.get(), context), "detect"));
  for (int i = 0; i < gp_list_count(list.get()); ++i) {
    const char* model = nullptr;
    const char* port = nullptr;
    gp_list_get_name(list.get(), i, &model);
    gp_list_get_value(list.get(), i, &port);
    cameras.push_back({model ? model : "", port ? port : ""});
  }
  for (const std::string& port : options.extra_ports) {
    const int index = gp_port_info_list_lookup_path(lists.ports.get(), port.c_str());
    if (index < GP_OK) continue;
    GPPortInfo info;
    GPPortType type = GP_PORT_NONE;
    if (gp_port_info_list_get_info(lists.ports.get(), index, &info) < GP_OK) continue;
    gp_port_info_get_type(info, &type);
    const int n = gp_abilities_list_count(lists.abilities.get());
    for (int i = 0; i < n; ++i) {
      CameraAbilities a;
      if (gp_abilities_list_get_abilities(lists.abilities.get(), i, &a) < GP_OK) continue;
      if ((a.port & type) && std::string(a.model) != kMassStorageModel) cameras.push_back({a.model, port});
    }
  }
  return cameras;
}

// Reads a widget's value as text, whatever its type.
std::string WidgetValue(CameraWidget* w) {
  CameraWidgetType type;
  gp_widget_get_type(w, &type);
  switch (type) {
    case GP_WIDGET_TEXT:
    case GP_WIDGET_RADIO:
    case GP_WIDGET_MENU: {
      const char* value = nullptr;
      gp_widget_get_value(w, &value);
      return value ? value : "";
    }
    case GP_WIDGET_RANGE: {
      float value = 0;
      gp_widget_get_value(w, &value);
      return std::to_string(value);
    }
    case GP_WIDGET_TOGGLE:
    case GP_WIDGET_DATE: {
      int value = 0;
      gp_widget_get_value(w, &value);
      return std::to_string(value);
    }
    default: return "";
  }
}

SettingInfo DescribeWidget(CameraWidget* w, const std::string& logical_name) {
  SettingInfo s;
  const char* name = nullptr;
  const char* label = nullptr;
  gp_widget_get_name(w, &name);
  gp_widget_get_label(w, &label);
  s.name = logical_name;
  s.widget = name ? name : "";
  s.label = label ? label : "";
  s.value = WidgetValue(w);
  int read_only = 0;
  gp_widget_get_readonly(w, &read_only);
  s.read_only = read_only != 0;
  CameraWidgetType type;
  gp_widget_get_type(w, &type);
  if (type == GP_WIDGET_RADIO || type == GP_WIDGET_MENU) {
    for (int i = 0; i < gp_widget_count_choices(w); ++i) {
      const char* choice = nullptr;
      if (gp_widget_get_choice(w, i, &choice) >= GP_OK && choice) s.choices.push_back(choice);
    }
  }
  return s;
}

// The widget behind a logical name (its vendor names tried in order) or a plain widget name in
// a configuration tree; nullptr when absent.
CameraWidget* FindWidget(CameraWidget* root, const std::string& name) {
  const std::vector<std::string>& candidates = WidgetNamesFor(name);
  const std::vector<std::string> names = candidates.empty() ? std::vector<std::string>{name} : candidates;
  for (const std::string& widget_name : names) {
    CameraWidget* w = nullptr;
    if (gp_widget_get_child_by_name(root, widget_name.c_str(), &w) >= GP_OK) return w;
  }
  return nullptr;
}

std::string Join(const std::vector<std::string>& values) {
  std::string out;
  for (const std::string& v : values) out += (out.empty() ? "" : ", ") + v;
  return out;
}

class GphotoCamera : public Camera {
 public:
  explicit GphotoCamera(const CameraOptions& options) : options_(options) {}
  ~GphotoCamera() override {
    worker_.Run([this] {
      camera_.reset();
      context_.reset();
      return 0;
    });
  }

  // Finds the camera and initialises it; on the worker thread.
  Status Open() {
    return worker_.Run([this] {
      context_ = std::make_unique<DeadlineContext>();
      context_->Arm(options_.call_timeout_ms);
      if (options_.model.empty() || options_.port.empty()) {
        M23_ASSIGN_OR_RETURN(std::vector<CameraInfo> found, Detect(options_, context_->get()));
        for (const CameraInfo& c : found) {
          if ((options_.model.empty() || c.model == options_.model) &&
              (options_.port.empty() || c.port == options_.port)) {
            info_ = c;
            break;
          }
        }
        if (info_.model.empty()) {
          std::string what = options_.model.empty() ? "any camera" : "camera '" + options_.model + "'";
          return NotFound("no " + what + " found by libgphoto2 (" + std::to_string(found.size()) +
                          " detected); is it on, in PTP mode and plugged in?");
        }
      } else {
        info_ = {options_.model, options_.port};
      }
      return InitCamera();
    });
  }

  const CameraInfo& info() const override { return info_; }

  StatusOr<std::string> Summary() override {
    CameraText text;
    M23_RETURN_IF_ERROR(Call("summary", options_.call_timeout_ms,
                             [&](::Camera* c, GPContext* ctx) { return gp_camera_get_summary(c, &text, ctx); }));
    return std::string(text.text);
  }

  StatusOr<std::vector<SettingInfo>> ListSettings() override {
    std::vector<SettingInfo> out;
    M23_RETURN_IF_ERROR(WithConfig("list settings", [&](CameraWidget* root) {
      for (const std::string& name : LogicalSettingNames()) {
        if (CameraWidget* w = FindWidget(root, name)) out.push_back(DescribeWidget(w, name));
      }
      return GP_OK;
    }));
    return out;
  }

  StatusOr<SettingInfo> GetSetting(const std::string& name) override {
    std::optional<SettingInfo> out;
    M23_RETURN_IF_ERROR(WithConfig("get " + name, [&](CameraWidget* root) {
      if (CameraWidget* w = FindWidget(root, name)) out = DescribeWidget(w, name);
      return GP_OK;
    }));
    if (!out) return NotFound(Missing(name));
    return *out;
  }

  Status SetSetting(const std::string& name, const std::string& value) override {
    // Check the value against the offered ones first, so a bad value is an input error.
    M23_ASSIGN_OR_RETURN(SettingInfo current, GetSetting(name));
    if (current.read_only) return InvalidInput("setting '" + name + "' (" + current.widget + ") is read-only");
    if (!current.choices.empty() &&
        std::find(current.choices.begin(), current.choices.end(), value) == current.choices.end()) {
      return InvalidInput("setting '" + name + "' (" + current.widget + "): the camera does not offer '" + value +
                          "'; it offers: " + Join(current.choices));
    }
    const std::string widget_name = current.widget;
    return Call("set " + name + "=" + value, options_.call_timeout_ms, [&](::Camera* c, GPContext* ctx) {
      CameraWidget* raw = nullptr;
      int r = gp_camera_get_config(c, &raw, ctx);
      if (r < GP_OK) return r;
      WidgetPtr root(raw);
      CameraWidget* w = nullptr;
      if ((r = gp_widget_get_child_by_name(root.get(), widget_name.c_str(), &w)) < GP_OK) return r;
      CameraWidgetType type;
      gp_widget_get_type(w, &type);
      if (type == GP_WIDGET_RANGE) {
        const float f = std::strtof(value.c_str(), nullptr);
        r = gp_widget_set_value(w, &f);
      } else if (type == GP_WIDGET_TOGGLE || type == GP_WIDGET_DATE) {
        const int i = std::atoi(value.c_str());
        r = gp_widget_set_value(w, &i);
      } else {
        r = gp_widget_set_value(w, value.c_str());
      }
      if (r < GP_OK) return r;
      return gp_camera_set_config(c, root.get(), ctx);
    });
  }

  StatusOr<CaptureResult> Capture(const CaptureRequest& request) override {
    CaptureResult result;
    stats_ = {};
    M23_RETURN_IF_ERROR(EnsureDirectory(request.out_dir));
    const auto start = Clock::now();
    std::vector<std::pair<std::string, std::string>> files;  // folder, name
    M23_RETURN_IF_ERROR(DrainEvents(nullptr));
    if (request.use_trigger) {
      M23_RETURN_IF_ERROR(Call("trigger capture", options_.capture_timeout_ms,
                               [](::Camera* c, GPContext* ctx) { return gp_camera_trigger_capture(c, ctx); }));
    } else {
      CameraFilePath path;
      M23_RETURN_IF_ERROR(Call("capture", options_.capture_timeout_ms, [&](::Camera* c, GPContext* ctx) {
        return gp_camera_capture(c, GP_CAPTURE_IMAGE, &path, ctx);
      }));
      files.emplace_back(path.folder, path.name);
    }
    M23_RETURN_IF_ERROR(WaitForFiles(request, &files));
    result.capture_ms = MsSince(start);
    const auto download_start = Clock::now();
    for (const auto& [folder, name] : files) {
      M23_ASSIGN_OR_RETURN(CapturedFile file, Download(folder, name, request));
      result.files.push_back(std::move(file));
    }
    result.download_ms = MsSince(download_start);
    result.busy_retries = stats_.busy_retries;
    result.reinits = stats_.reinits;
    GetLogger("drivers")->debug("capture: {} files in {:.1f} + {:.1f} ms", result.files.size(), result.capture_ms,
                                result.download_ms);
    return result;
  }

  StatusOr<std::string> CapturePreview() override {
    stats_ = {};
    std::string bytes;
    M23_RETURN_IF_ERROR(Call("capture preview", options_.capture_timeout_ms, [&](::Camera* c, GPContext* ctx) {
      CameraFile* raw = nullptr;
      int r = gp_file_new(&raw);
      if (r < GP_OK) return r;
      FilePtr file(raw);
      if ((r = gp_camera_capture_preview(c, file.get(), ctx)) < GP_OK) return r;
      const char* data = nullptr;
      unsigned long size = 0;
      if ((r = gp_file_get_data_and_size(file.get(), &data, &size)) < GP_OK) return r;
      bytes.assign(data, size);
      return GP_OK;
    }));
    if (bytes.size() < 4 || bytes.compare(0, 2, "\xFF\xD8") != 0) {
      return DeviceError("capture preview: camera " + info_.model + " sent " + std::to_string(bytes.size()) +
                             " bytes that are not a JPEG (no start-of-image marker)",
                         GP_ERROR_CORRUPTED_DATA);
    }
    return bytes;
  }

  Status EndPreview() override {
    const StatusOr<SettingInfo> viewfinder = GetSetting(kViewfinderWidget);
    if (!viewfinder.ok())
      return viewfinder.status().code() == StatusCode::kNotFound ? Status::Ok() : viewfinder.status();
    if (viewfinder->read_only || viewfinder->value == "0") return Status::Ok();
    return SetSetting(kViewfinderWidget, "0");
  }

 private:
  // The toggle that holds a body in live view (libgphoto2's ptp2 camlib, Canon EOS and Nikon).
  static constexpr const char* kViewfinderWidget = "viewfinder";

  struct Stats {
    int busy_retries = 0;
    int reinits = 0;
  };

  std::string Missing(const std::string& name) const {
    const auto& names = WidgetNamesFor(name);
    return "camera " + info_.model + " has no setting '" + name + "'" +
           (names.empty() ? std::string() : " (looked for widgets " + Join(names) + ")");
  }

  // Fetches the configuration tree and hands it to `use` (on the worker thread).
  Status WithConfig(const std::string& what, const std::function<int(CameraWidget*)>& use) {
    return Call(what, options_.call_timeout_ms, [&](::Camera* c, GPContext* ctx) {
      CameraWidget* raw = nullptr;
      const int r = gp_camera_get_config(c, &raw, ctx);
      if (r < GP_OK) return r;
      WidgetPtr root(raw);
      return use(root.get());
    });
  }

  // Some bodies also announce the file that capture() returned: keep each file once.
  static void AddFile(const std::string& folder, const std::string& name,
                      std::vector<std::pair<std::string, std::string>>* files) {
    const std::pair<std::string, std::string> file(folder, name);
    if (std::find(files->begin(), files->end(), file) == files->end()) files->push_back(file);
  }

  // Collects FILE_ADDED events until CAPTURE_COMPLETE, the expected count or the event timeout.
  Status WaitForFiles(const CaptureRequest& request, std::vector<std::pair<std::string, std::string>>* files) {
    const auto end = Clock::now() + std::chrono::milliseconds(options_.event_timeout_ms);
    while (Clock::now() < end) {
      if (request.expected_files > 0 && static_cast<int>(files->size()) >= request.expected_files) break;
      const int wait_ms = static_cast<int>(
          std::max<int64_t>(1, std::chrono::duration_cast<std::chrono::milliseconds>(end - Clock::now()).count()));
      CameraEventType type = GP_EVENT_UNKNOWN;
      std::string folder, name;
      M23_RETURN_IF_ERROR(Call("wait for event", wait_ms + options_.call_timeout_ms, [&](::Camera* c, GPContext* ctx) {
        void* data = nullptr;
        const int r = gp_camera_wait_for_event(c, std::min(wait_ms, 1000), &type, &data, ctx);
        if (r >= GP_OK && (type == GP_EVENT_FILE_ADDED) && data) {
          auto* path = static_cast<CameraFilePath*>(data);
          folder = path->folder;
          name = path->name;
        }
        std::free(data);  // the caller owns event data (CameraFilePath* or char*)
        return r;
      }));
      if (type == GP_EVENT_FILE_ADDED) AddFile(folder, name, files);
      if (type == GP_EVENT_CAPTURE_COMPLETE) break;
    }
    // Take what the camera has already queued for this exposure (e.g. CAPTURE_COMPLETE after
    // the last FILE_ADDED), so it cannot be mistaken for the next exposure's.
    M23_RETURN_IF_ERROR(DrainEvents(files));
    if (files->empty()) {
      return Timeout("capture: no file arrived within " + std::to_string(options_.event_timeout_ms) + " ms");
    }
    if (request.expected_files > 0 && static_cast<int>(files->size()) < request.expected_files) {
      return Timeout("capture: " + std::to_string(files->size()) + " of " + std::to_string(request.expected_files) +
                     " files arrived within " + std::to_string(options_.event_timeout_ms) + " ms");
    }
    return Status::Ok();
  }

  // Reads events already queued (wait 0 ms) until the camera has none. FILE_ADDED events go to
  // `files` when given; before a capture (files == nullptr) they are stale and only logged.
  Status DrainEvents(std::vector<std::pair<std::string, std::string>>* files) {
    for (int i = 0; i < 64; ++i) {
      CameraEventType type = GP_EVENT_TIMEOUT;
      std::string folder, name;
      M23_RETURN_IF_ERROR(Call("drain events", options_.call_timeout_ms, [&](::Camera* c, GPContext* ctx) {
        void* data = nullptr;
        const int r = gp_camera_wait_for_event(c, 0, &type, &data, ctx);
        if (r >= GP_OK && type == GP_EVENT_FILE_ADDED && data) {
          folder = static_cast<CameraFilePath*>(data)->folder;
          name = static_cast<CameraFilePath*>(data)->name;
        }
        std::free(data);
        return r;
      }));
      if (type == GP_EVENT_TIMEOUT) return Status::Ok();
      if (type != GP_EVENT_FILE_ADDED) continue;
      if (files) {
        AddFile(folder, name, files);
      } else {
        GetLogger("drivers")->warn("stale FILE_ADDED {}/{} before a capture: left on the camera", folder, name);
      }
    }
    return Status::Ok();
  }

  // Streams one file to a temporary name, verifies it, renames it into place, then deletes it
  // on the camera when asked. A corrupted transfer is downloaded once more before giving up.
  StatusOr<CapturedFile> Download(const std::string& folder, const std::string& name, const CaptureRequest& request) {
    CapturedFile out;
    out.camera_folder = folder;
    out.camera_name = name;
    out.path = request.out_dir / (request.name_prefix + name);
    int64_t expected_size = -1;
    M23_RETURN_IF_ERROR(Call("file info " + name, options_.call_timeout_ms, [&](::Camera* c, GPContext* ctx) {
      CameraFileInfo info;
      const int r = gp_camera_file_get_info(c, folder.c_str(), name.c_str(), &info, ctx);
      if (r >= GP_OK && (info.file.fields & GP_FILE_INFO_SIZE)) expected_size = static_cast<int64_t>(info.file.size);
      return r;
    }));
    // libgphoto2 reports a failed write as some camera error (a full disk came out as
    // "Directory not found"): the space and the file are checked here, and named.
    auto space = [&](int64_t needed) -> Status {
      const StatusOr<uint64_t> free_bytes = FreeBytes(request.out_dir);
      if (free_bytes.ok() && needed >= 0 && *free_bytes < static_cast<uint64_t>(needed) + (1u << 20)) {
        return IoError(request.out_dir.string() + ": no space left for " + name + " (" + std::to_string(needed) +
                       " bytes, " + std::to_string(*free_bytes) + " free)");
      }
      return Status::Ok();
    };
    M23_RETURN_IF_ERROR(space(expected_size));
    Status last;
    for (int attempt = 0; attempt < 2; ++attempt) {
      AtomicOutput output(out.path);
      int open_errno = 0;
      const Status got = Call("download " + name, options_.download_timeout_ms, [&](::Camera* c, GPContext* ctx) {
        const int fd = ::open(output.temp_path().c_str(), O_CREAT | O_WRONLY | O_TRUNC | O_CLOEXEC, 0644);
        if (fd < 0) {
          open_errno = errno;
          return GP_ERROR_OS_FAILURE;
        }
        CameraFile* raw = nullptr;
        if (gp_file_new_from_fd(&raw, fd) < GP_OK) {
          ::close(fd);
          return GP_ERROR_NO_MEMORY;
        }
        FilePtr file(raw);  // closes fd
        return gp_camera_file_get(c, folder.c_str(), name.c_str(), GP_FILE_TYPE_NORMAL, file.get(), ctx);
      });
      if (open_errno != 0) {
        return IoError(output.temp_path().string() + ": cannot write the download: " + std::strerror(open_errno));
      }
      if (!got.ok()) {
        M23_RETURN_IF_ERROR(space(std::max<int64_t>(expected_size, 0)));  // a full disk, not the camera
        return got;
      }
      last = CheckDownloadedFile(output.temp_path(), name, expected_size);
      if (!last.ok()) {
        GetLogger("drivers")->warn("{}; downloading again", last.message());
        continue;
      }
      M23_ASSIGN_OR_RETURN(out.sha256, Sha256OfFile(output.temp_path()));
      M23_RETURN_IF_ERROR(output.Commit());
      // Re-read what is now under the final name: the rename must not have changed a byte.
      M23_ASSIGN_OR_RETURN(std::string reread, Sha256OfFile(out.path));
      if (reread != out.sha256) return IoError(out.path.string() + ": checksum changed after rename");
      std::error_code ec;
      out.size_bytes = fs::file_size(out.path, ec);
      if (request.delete_from_camera) {
        M23_RETURN_IF_ERROR(Call("delete " + name, options_.call_timeout_ms, [&](::Camera* c, GPContext* ctx) {
          return gp_camera_file_delete(c, folder.c_str(), name.c_str(), ctx);
        }));
      }
      return out;
    }
    return last;
  }

  // Runs `call` on the worker under a deadline, retrying Busy and recovering a lost link.
  Status Call(const std::string& what, int timeout_ms, const std::function<int(::Camera*, GPContext*)>& call) {
    int backoff_ms = options_.busy_backoff_ms;
    int busy_left = options_.busy_retries;
    int reinits_left = options_.reinit_attempts;
    for (;;) {
      std::string detail;
      bool expired = false;
      const int r = worker_.Run([&] {
        if (!camera_) return GP_ERROR_IO_USB_FIND;  // lost earlier and not back
        context_->Arm(timeout_ms);
        const int code = call(camera_.get(), context_->get());
        detail = context_->last_error();
        expired = context_->Expired();
        return code;
      });
      if (r >= GP_OK) return Status::Ok();
      if (r == GP_ERROR_TIMEOUT || (r == GP_ERROR_CANCEL && expired)) {
        return Timeout(what + ": camera " + info_.model + " did not answer within " + std::to_string(timeout_ms) +
                       " ms" + (detail.empty() ? "" : " (" + detail + ")"));
      }
      if (r == GP_ERROR_CAMERA_BUSY && busy_left > 0) {
        --busy_left;
        ++stats_.busy_retries;
        GetLogger("drivers")->debug("{}: camera busy, retrying in {} ms", what, backoff_ms);
        std::this_thread::sleep_for(std::chrono::milliseconds(backoff_ms));
        backoff_ms = std::min(2 * backoff_ms, options_.busy_backoff_max_ms);
        continue;
      }
      if (IsLinkLost(r) && reinits_left > 0) {
        GetLogger("drivers")->warn("{}: {}; re-initialising the camera", what, gp_result_as_string(r));
        const Status s = Reinit(&reinits_left);
        if (!s.ok()) return s.WithContext(what);
        continue;
      }
      Status status = GphotoStatus(r, what, detail);
      if (r == GP_ERROR_CAMERA_BUSY)
        status = status.WithContext("still busy after " + std::to_string(options_.busy_retries) + " retries");
      return status;
    }
  }

  // Exits and re-initialises the camera, up to `*attempts_left` times; then a USB reset and one
  // more try; then gives up. Runs the libgphoto2 parts on the worker.
  Status Reinit(int* attempts_left) {
    Status last;
    while (*attempts_left > 0) {
      --*attempts_left;
      ++stats_.reinits;
      last = worker_.Run([this] {
        camera_.reset();
        return InitCamera();
      });
      if (last.ok()) return last;
      GetLogger("drivers")->warn("re-initialising {} on {} failed: {}", info_.model, info_.port, last.message());
    }
    std::string usb_note;
    int bus = 0, device = 0;
    if (!options_.usb_reset) {
      usb_note = "USB reset disabled (usb_reset = false)";
    } else if (!ParseUsbPort(info_.port, &bus, &device).ok()) {
      usb_note = "USB reset not possible: port " + info_.port + " is not a USB port";
    } else {
      const Status reset = ResetUsbDevice(bus, device);
      if (reset.ok()) {
        std::this_thread::sleep_for(std::chrono::seconds(2));  // let it re-enumerate
        last = worker_.Run([this] {
          // After a reset the device number changes: find the same model again.
          CameraOptions by_model = options_;
          by_model.port.clear();
          context_->Arm(options_.call_timeout_ms);
          auto found = Detect(by_model, context_->get());
          if (found.ok()) {
            for (const CameraInfo& c : *found)
              if (c.model == info_.model) info_.port = c.port;
          }
          return InitCamera();
        });
        if (last.ok()) return last;
        usb_note = "a USB reset of " + std::to_string(bus) + ":" + std::to_string(device) + " did not help";
      } else {
        usb_note = "USB reset failed: " + reset.message();
      }
    }
    return Disconnected("giving up on camera " + info_.model + " on " + info_.port + ": it did not come back after " +
                        std::to_string(options_.reinit_attempts) + " re-initialisations (" + usb_note +
                        "; last error: " + last.message() + "). Check its cable, power and sleep setting, then reopen");
  }

  // Creates and initialises camera_ for info_; on the worker thread.
  Status InitCamera() {
    context_->Arm(options_.call_timeout_ms);
    M23_ASSIGN_OR_RETURN(Loaded lists, LoadLists(context_->get()));
    const int model_index = gp_abilities_list_lookup_model(lists.abilities.get(), info_.model.c_str());
    if (model_index < GP_OK) {
      return NotFound("no camera library supports model '" + info_.model + "'" +
                      (options_.camlibs_dir.empty() ? "" : " (CAMLIBS=" + options_.camlibs_dir + ")"));
    }
    CameraAbilities abilities;
    M23_RETURN_IF_ERROR(GphotoStatus(gp_abilities_list_get_abilities(lists.abilities.get(), model_index, &abilities),
                                     "abilities of " + info_.model));
    const int port_index = gp_port_info_list_lookup_path(lists.ports.get(), info_.port.c_str());
    if (port_index < GP_OK) return NotFound("port '" + info_.port + "' is unknown to libgphoto2");
    GPPortInfo port;
    M23_RETURN_IF_ERROR(GphotoStatus(gp_port_info_list_get_info(lists.ports.get(), port_index, &port), "port info"));
    ::Camera* raw = nullptr;
    M23_RETURN_IF_ERROR(GphotoStatus(gp_camera_new(&raw), "new camera"));
    CameraPtr camera(raw);
    M23_RETURN_IF_ERROR(GphotoStatus(gp_camera_set_abilities(raw, abilities), "set abilities"));
    M23_RETURN_IF_ERROR(GphotoStatus(gp_camera_set_port_info(raw, port), "set port"));
    const int r = gp_camera_init(raw, context_->get());
    if (r < GP_OK) {
      // gp_camera_unref on a camera that failed init must not call exit first; release plainly.
      gp_camera_unref(camera.release());
      return GphotoStatus(r, "open " + info_.model + " on " + info_.port, context_->last_error());
    }
    camera_ = std::move(camera);
    GetLogger("drivers")->info("camera {} on {} ready", info_.model, info_.port);
    return Status::Ok();
  }

  CameraOptions options_;
  CameraInfo info_;
  Stats stats_;
  // Touched only on the worker thread:
  std::unique_ptr<DeadlineContext> context_;
  CameraPtr camera_;
  Worker worker_;  // last: destroyed first, after the destructor has released the camera
};

}  // namespace

StatusOr<std::vector<CameraInfo>> DetectGphotoCameras(const CameraOptions& options) {
  PrepareLibgphoto2(options);
  DeadlineContext context;
  context.Arm(options.call_timeout_ms);
  return Detect(options, context.get());
}

StatusOr<std::unique_ptr<Camera>> OpenGphotoCamera(const CameraOptions& options) {
  PrepareLibgphoto2(options);
  auto camera = std::make_unique<GphotoCamera>(options);
  M23_RETURN_IF_ERROR(camera->Open());
  return std::unique_ptr<Camera>(std::move(camera));
}

}  // namespace m23
