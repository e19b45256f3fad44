find_package(PkgConfig REQUIRED)
pkg_check_modules(GPHOTO2_TEST REQUIRED IMPORTED_TARGET libgphoto2)

# The real libgphoto2 driver against our virtual camlib (and `rig camera`, capture/camera_command.h, on it).
m23_add_test(NAME drivers/camera_virtual SRCS gphoto2_virtual_test.cc ../../../drivers/camera/virtual/test_chart.cc
  LINK_LIBS m23::camera m23::capture PkgConfig::GPHOTO2_TEST LABELS camera-virtual TIMEOUT 120)
target_compile_definitions(drivers_camera_virtual PRIVATE M23_VCAM_CAMLIBS_DIR="${M23_VCAM_CAMLIBS_DIR}")
add_dependencies(drivers_camera_virtual m23_vcam)

m23_add_test(NAME drivers/camera_fake SRCS fake_camera_test.cc LINK_LIBS m23::camera TIMEOUT 60)
