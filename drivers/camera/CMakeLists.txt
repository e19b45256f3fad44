# drivers/camera: the Camera interface, its libgphoto2 implementation, an in-process fake, image
# decoding (LibRaw, OpenCV, libexif), and the virtual camlib that libgphoto2 loads for CI.
find_package(PkgConfig REQUIRED)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs)
pkg_check_modules(GPHOTO2 REQUIRED IMPORTED_TARGET libgphoto2)
pkg_check_modules(LIBUSB REQUIRED IMPORTED_TARGET libusb-1.0)

# The virtual camera: a libgphoto2 camlib, alone in its own directory so that CAMLIBS can point
# at it (libgphoto2 then loads no other camlib). Built as a module: libgphoto2 dlopen()s it.
add_library(m23_vcam MODULE virtual/virtual_camlib.cc virtual/shot_source.cc virtual/test_chart.cc)
target_include_directories(m23_vcam PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_options(m23_vcam PRIVATE ${M23_WARNINGS})
target_link_libraries(m23_vcam PRIVATE PkgConfig::GPHOTO2 opencv_core opencv_imgproc opencv_imgcodecs)
set_target_properties(m23_vcam PROPERTIES PREFIX "" OUTPUT_NAME "m23_vcam"
  LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/camlibs
  CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
# Where the virtual camlib lands, for tests and `--virtual`.
set(M23_VCAM_CAMLIBS_DIR ${CMAKE_BINARY_DIR}/camlibs CACHE INTERNAL "Directory of the virtual camlib")

m23_add_library(NAME camera
  SRCS
    camera.cc
    fake_camera.cc
    file_check.cc
    internal/gphoto2_camera.cc
    internal/gphoto2_util.cc
    internal/usb_reset.cc
  PUBLIC_LINK_LIBS
    m23::core
  PRIVATE_LINK_LIBS
    PkgConfig::GPHOTO2
    PkgConfig::LIBUSB
    Threads::Threads
)
# VirtualCamlibsDir() needs to know where the camlib is; $M23_VCAM_CAMLIBS overrides it.
set_source_files_properties(camera.cc PROPERTIES
  COMPILE_DEFINITIONS "M23_VCAM_CAMLIBS_DIR=\"${M23_VCAM_CAMLIBS_DIR}\"")
add_dependencies(m23_camera m23_vcam)
