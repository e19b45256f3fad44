// The logic of `merge23d rig camera {list,summary,get NAME,set NAME=VALUE,capture --out DIR,
// preview --out F.jpg [--repeat N]}`,
// beside the rig doctor (the rig's commands on its devices), so that apps/ only parses the
// command line and the driver library holds only the driver.
#pragma once

#include <filesystem>
#include <ostream>
#include <string>

#include "drivers/camera/camera.h"

namespace m23 {

/// One `rig camera` invocation.
struct CameraCommand {
  std::string action;             ///< "list", "summary", "get", "set", "capture" or "preview".
  std::string argument;           ///< get: NAME; set: NAME=VALUE; otherwise empty.
  std::filesystem::path out_dir;  ///< capture: --out DIR; preview: --out FILE (required).
  /// preview: frames taken (>= 1), each replacing the file whole (a viewer that reloads it
  /// never sees half a frame).
  int repeat = 1;
  bool use_trigger = false;     ///< capture: --trigger (trigger, then wait for FILE_ADDED).
  bool keep_on_camera = false;  ///< capture: --keep (do not delete files on the camera).
  bool json = false;            ///< --json: machine-readable output on `out`.
  /// --virtual: use the virtual camera (our camlib) on port disk:<virtual_root>; camlibs_dir
  /// defaults to the build's camlib directory (or $M23_VCAM_CAMLIBS when set).
  bool use_virtual = false;
  std::filesystem::path virtual_root = "vcam";  ///< --virtual-root DIR: the virtual camera's folder.
};

/// Runs `command` with `options` (from the rig config), writing results to `out`. Errors are
/// returned, not printed: InvalidInput for a bad command or value (exit 2), device statuses for
/// the camera's failures (exit 1).
Status RunCameraCommand(const CameraCommand& command, const CameraOptions& options, std::ostream& out);

}  // namespace m23
