// The libgphoto2 Camera. Private to drivers/camera: callers use OpenCamera() / DetectCameras().
#pragma once

#include <memory>
#include <vector>

#include "drivers/camera/camera.h"

namespace m23 {

/// Cameras libgphoto2 autodetects, plus `options.extra_ports` with the camlib models that accept
/// their port type (the generic "Mass Storage Camera" left out of those).
StatusOr<std::vector<CameraInfo>> DetectGphotoCameras(const CameraOptions& options);

/// Opens a camera through libgphoto2 (all its calls then run on the camera's worker thread).
StatusOr<std::unique_ptr<Camera>> OpenGphotoCamera(const CameraOptions& options);

}  // namespace m23
