#include "drivers/camera/internal/gphoto2_util.h"

namespace m23::gphoto2 {

bool IsLinkLost(int code) {
  switch (code) {
    case GP_ERROR_IO:
    case GP_ERROR_IO_INIT:
    case GP_ERROR_IO_READ:
    case GP_ERROR_IO_WRITE:
    case GP_ERROR_IO_UPDATE:
    case GP_ERROR_IO_USB_CLEAR_HALT:
    case GP_ERROR_IO_USB_FIND:
    case GP_ERROR_IO_LOCK: return true;
    default: return false;
  }
}

Status GphotoStatus(int code, const std::string& what, const std::string& detail) {
  if (code >= GP_OK) return Status::Ok();
  std::string message = what + ": " + gp_result_as_string(code) + " (gphoto2 " + std::to_string(code) + ")";
  if (!detail.empty()) message += ": " + detail;
  switch (code) {
    case GP_ERROR_CAMERA_BUSY: return Busy(message);
    case GP_ERROR_TIMEOUT: return Timeout(message);
    case GP_ERROR_CANCEL: return Cancelled(message);
    case GP_ERROR_BAD_PARAMETERS: return InvalidInput(message);
    case GP_ERROR_MODEL_NOT_FOUND:
    case GP_ERROR_FILE_NOT_FOUND:
    case GP_ERROR_DIRECTORY_NOT_FOUND:
    case GP_ERROR_UNKNOWN_PORT: return NotFound(message);
    case GP_ERROR_IO_USB_CLAIM:
      return DeviceError(message +
                             ". Another program holds the camera's USB interface; usually the desktop's file "
                             "manager (gvfs-gphoto2-volume-monitor / gvfsd-gphoto2) mounted it when it was plugged "
                             "in. Unmount the camera in the file manager (or `gio mount -u gphoto2://...`), or stop "
                             "it with `pkill -f gvfsd-gphoto2` and `systemctl --user stop "
                             "gvfs-gphoto2-volume-monitor`, then retry",
                         code);
    default:
      if (IsLinkLost(code)) return Disconnected(message);
      return DeviceError(message, code);
  }
}

}  // namespace m23::gphoto2
