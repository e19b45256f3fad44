// libgphoto2 glue private to drivers/camera: RAII owners for its C handles and the one mapping
// of its return codes onto Status. Only .cc files of this folder include this header.
#pragma once

#include <gphoto2/gphoto2.h>

#include <memory>
#include <string>

#include "core/status.h"

namespace m23::gphoto2 {

struct ContextUnref {
  void operator()(GPContext* p) const { gp_context_unref(p); }
};
struct CameraUnref {  // exits the camera (closing its port) before releasing it
  void operator()(::Camera* p) const {
    gp_camera_exit(p, nullptr);
    gp_camera_unref(p);
  }
};
struct FileUnref {
  void operator()(CameraFile* p) const { gp_file_unref(p); }
};
struct WidgetFree {  // for the root of a widget tree only: it frees the children too
  void operator()(CameraWidget* p) const { gp_widget_free(p); }
};
struct ListUnref {
  void operator()(CameraList* p) const { gp_list_unref(p); }
};
struct AbilitiesListFree {
  void operator()(CameraAbilitiesList* p) const { gp_abilities_list_free(p); }
};
struct PortInfoListFree {
  void operator()(GPPortInfoList* p) const { gp_port_info_list_free(p); }
};

using ContextPtr = std::unique_ptr<GPContext, ContextUnref>;
using CameraPtr = std::unique_ptr<::Camera, CameraUnref>;
using FilePtr = std::unique_ptr<CameraFile, FileUnref>;
using WidgetPtr = std::unique_ptr<CameraWidget, WidgetFree>;
using ListPtr = std::unique_ptr<CameraList, ListUnref>;
using AbilitiesListPtr = std::unique_ptr<CameraAbilitiesList, AbilitiesListFree>;
using PortInfoListPtr = std::unique_ptr<GPPortInfoList, PortInfoListFree>;

/// The one mapping of a libgphoto2 return code onto a Status. `what` names the operation
/// ("capture", "set iso"); `detail`, when not empty, is the camlib's own message. Busy -> kBusy,
/// timeouts -> kTimeout, I/O and "device not found" -> kDisconnected, bad parameters ->
/// kInvalidInput, missing files or models -> kNotFound, the USB claim error (-53) -> kDeviceError
/// with its usual cause and the fix, anything else -> kDeviceError with the code.
Status GphotoStatus(int code, const std::string& what, const std::string& detail = {});

/// Whether a code means the link to the camera is lost (re-initialising may help).
bool IsLinkLost(int code);

}  // namespace m23::gphoto2
