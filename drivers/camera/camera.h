// The rig's camera: detection, settings by logical name, capture and verified download.
//
// A Camera is made by OpenCamera() from CameraOptions: "gphoto2" (a real or virtual camera
// through libgphoto2, drivers/camera/gphoto2_camera.cc) or "fake" (in process, fake_camera.h).
// Settings have logical names mapped to each vendor's widget names (docs/camera.md, table):
//   iso, shutter, aperture, image_format, capture_target.
// Errors follow core/status.h: bad values are kInvalidInput naming the setting and the values the
// camera offers; device failures are kTimeout, kBusy, kDisconnected or kDeviceError.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "core/config.h"
#include "core/options.h"
#include "core/status.h"

namespace m23 {

/// The logical setting names every Camera understands, in display order.
const std::vector<std::string>& LogicalSettingNames();

/// The vendor widget names tried, in order, for a logical setting (empty for an unknown name).
const std::vector<std::string>& WidgetNamesFor(const std::string& logical_name);

/// Parses a shutter speed as cameras name it: "1/60", "0.5", "2", "2s", "0.0080s" -> seconds.
/// InvalidInput naming the value otherwise.
StatusOr<double> ParseShutterSpeed(const std::string& value);

/// The directory holding the virtual camlib built with this library ($M23_VCAM_CAMLIBS when set):
/// what CameraOptions::camlibs_dir is for the virtual camera.
std::string VirtualCamlibsDir();

/// How to find, open and drive a camera. Every field has a default; Check() names a bad field.
struct CameraOptions {
  std::string driver = "gphoto2";  ///< "gphoto2" or "fake".
  std::string model;               ///< Camera model as libgphoto2 names it; empty: the first found.
  std::string port;                ///< Port, e.g. "usb:001,007" or "disk:/tmp/vcam"; empty: any.
  /// Where libgphoto2 loads camlibs from (sets CAMLIBS before first use); empty: the system's.
  /// The virtual camera's directory (M23_VCAM_CAMLIBS_DIR) goes here.
  std::string camlibs_dir;
  /// Ports to probe besides libgphoto2's autodetection, e.g. "disk:/tmp/vcam". libgphoto2 only
  /// autodetects USB bodies and DCIM mass storage, so a virtual camera is found through these.
  std::vector<std::string> extra_ports;
  int call_timeout_ms = 10000;      ///< Deadline of one libgphoto2 call (settings, listing), ms.
  int capture_timeout_ms = 30000;   ///< Deadline of one capture or trigger, exposure included, ms.
  int download_timeout_ms = 60000;  ///< Deadline of one file's download, ms.
  int event_timeout_ms = 5000;      ///< How long to wait for FILE_ADDED / CAPTURE_COMPLETE, ms.
  int busy_retries = 8;             ///< Retries of a call the camera answers Busy.
  int busy_backoff_ms = 20;         ///< First wait before retrying a Busy call, doubled each time, ms.
  int busy_backoff_max_ms = 1000;   ///< Longest wait between Busy retries, ms.
  int reinit_attempts = 2;          ///< Re-initialisations after an I/O or "device not found" error.
  bool usb_reset = true;            ///< Reset the USB device (libusb) when re-initialising fails.

  /// Ok, or InvalidInput naming the first bad field ("camera.busy_retries: ...") and what was expected.
  Status Check() const;
  template <typename Self, typename Visit>
  static void Fields(Self& self, Visit&& visit) {
    visit("driver", self.driver, Opt().OneOf({"gphoto2", "fake"}).Help("libgphoto2, or the in-process fake"));
    visit("model", self.model, Opt().Help("model as libgphoto2 names it (empty: the first found)"));
    visit("port", self.port, Opt().Help("e.g. usb:001,007 (empty: any)"));
    visit("camlibs_dir", self.camlibs_dir, Opt().Help("where libgphoto2 loads camlibs from (empty: the system's)"));
    visit("extra_ports", self.extra_ports, Opt().Help("ports to probe besides autodetection, type:path"));
    visit("call_timeout_ms", self.call_timeout_ms, Opt().Above(0).Help("deadline of one libgphoto2 call, ms"));
    visit("capture_timeout_ms", self.capture_timeout_ms, Opt().Above(0).Help("deadline of one capture, ms"));
    visit("download_timeout_ms", self.download_timeout_ms, Opt().Above(0).Help("deadline of one download, ms"));
    visit("event_timeout_ms", self.event_timeout_ms, Opt().Above(0).Help("wait for a camera event, ms"));
    visit("busy_retries", self.busy_retries, Opt().AtLeast(0).Help("retries of a call answered Busy"));
    visit("busy_backoff_ms", self.busy_backoff_ms, Opt().Above(0).Help("first wait before a Busy retry, ms"));
    visit("busy_backoff_max_ms", self.busy_backoff_max_ms, Opt().Above(0).Help("longest wait between retries, ms"));
    visit("reinit_attempts", self.reinit_attempts, Opt().AtLeast(0).Help("re-initialisations after an I/O error"));
    visit("usb_reset", self.usb_reset, Opt().Help("reset the USB device when re-initialising fails"));
  }
};

/// Reads CameraOptions from a TOML table (keys as the field names). Check() is not called.
void ReadCameraOptions(ConfigSection section, CameraOptions* options);

/// A camera found by detection.
struct CameraInfo {
  std::string model;  ///< e.g. "Canon EOS 5D Mark III".
  std::string port;   ///< e.g. "usb:001,007".
};

/// One setting: its logical name, the vendor widget behind it, value and offered values.
struct SettingInfo {
  std::string name;                  ///< Logical name, e.g. "aperture"; or the widget name for others.
  std::string widget;                ///< Vendor widget name, e.g. "f-number".
  std::string label;                 ///< The camera's label, e.g. "Aperture".
  std::string value;                 ///< Current value as the camera writes it, e.g. "5.6".
  std::vector<std::string> choices;  ///< Values the camera offers (empty: free text or range).
  bool read_only = false;            ///< Whether the camera refuses changes.
};

/// What one capture should do with the files it produces.
struct CaptureRequest {
  std::filesystem::path out_dir;   ///< Folder the files are written to (created when missing).
  std::string name_prefix;         ///< Prepended to the camera's file names ("" keeps them as is).
  bool delete_from_camera = true;  ///< Delete each file on the camera once verified on disk.
  bool use_trigger = false;        ///< Trigger, then wait for FILE_ADDED events (else capture call).
  /// Files the exposure must produce (e.g. 2 for RAW + JPEG); 0: whatever arrives before
  /// CAPTURE_COMPLETE or the event timeout.
  int expected_files = 0;
};

/// One downloaded file, verified: its size matches the camera's and its checksum the bytes read.
struct CapturedFile {
  std::filesystem::path path;  ///< Where it was written.
  std::string camera_folder;   ///< Folder on the camera, e.g. "/store_00020001/DCIM/100CANON".
  std::string camera_name;     ///< Name on the camera, e.g. "IMG_0042.CR2".
  uint64_t size_bytes = 0;     ///< Size on disk, equal to the size the camera reported.
  std::string sha256;          ///< Hex SHA-256 of the file on disk.
};

/// What a capture did: the files, and what it took to get them.
struct CaptureResult {
  std::vector<CapturedFile> files;  ///< In the order the camera produced them (RAW first).
  double capture_ms = 0;            ///< Time in the capture or trigger call (and event wait).
  double download_ms = 0;           ///< Time downloading, verifying and deleting.
  int busy_retries = 0;             ///< Calls retried because the camera was busy.
  int reinits = 0;                  ///< Re-initialisations the capture needed.
};

/// A camera. Not thread-safe: one owner calls it (the gphoto2 camera runs its own worker thread).
class Camera {
 public:
  virtual ~Camera() = default;

  /// The model and port this camera was opened on.
  virtual const CameraInfo& info() const = 0;

  /// The camera's own summary text (model, firmware, battery, ...).
  virtual StatusOr<std::string> Summary() = 0;

  /// The logical settings the camera has (those it lacks are left out).
  virtual StatusOr<std::vector<SettingInfo>> ListSettings() = 0;

  /// One setting by logical name (or by vendor widget name). NotFound when the camera lacks it.
  virtual StatusOr<SettingInfo> GetSetting(const std::string& name) = 0;

  /// Sets a setting by logical (or widget) name. InvalidInput listing the offered values when
  /// `value` is not one of them; the value is never rounded to a neighbour.
  virtual Status SetSetting(const std::string& name, const std::string& value) = 0;

  /// Takes one exposure and downloads every file it produced into `request.out_dir`.
  virtual StatusOr<CaptureResult> Capture(const CaptureRequest& request) = 0;

  /// One live-view frame, for framing and focus: the JPEG bytes as the camera encodes them,
  /// nothing stored on its card. A body without live view answers with a DeviceError.
  virtual StatusOr<std::string> CapturePreview() = 0;

  /// Leaves live view where the body shows it by a `viewfinder` toggle (Canon EOS and many Nikon
  /// bodies stay in live view, mirror up, after previews until it is set back to 0; their next
  /// capture may then skip autofocus). Ok, doing nothing, on a body without one or not in it.
  virtual Status EndPreview() = 0;
};

/// Cameras libgphoto2 detects (plus `extra_ports` a camlib accepts). The fake lists itself.
StatusOr<std::vector<CameraInfo>> DetectCameras(const CameraOptions& options);

/// Opens the camera `options` names (model and port, or the first found).
StatusOr<std::unique_ptr<Camera>> OpenCamera(const CameraOptions& options);

}  // namespace m23
