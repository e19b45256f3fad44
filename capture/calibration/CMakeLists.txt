# Calibration (m23_calibration): sphere detection, light calibration from mirror and matte
# spheres, camera intrinsics from chessboards (docs/light-calibration.md).
m23_add_library(NAME calibration
  SRCS
    internal/sphere_fit.cc
    spheres.cc
    light_calibration.cc
    camera_calibration.cc
  PUBLIC_LINK_LIBS
    m23::core
  PRIVATE_LINK_LIBS
    m23::lights
    opencv_imgproc
    opencv_calib3d
)
