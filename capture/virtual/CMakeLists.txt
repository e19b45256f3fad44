# capture/virtual: the virtual rig. The scene renderer (object on a turntable, mirror and matte
# spheres, LED rings), the shot writer the virtual camera's render command runs, and the glue that
# starts the real firmware in simavr and points the real camera driver at the virtual camlib.
find_package(TIFF REQUIRED)
m23_add_library(NAME virtual_rig
  SRCS
    internal/dng_writer.cc
    scene.cc
    shot.cc
    virtual_rig.cc
  PUBLIC_LINK_LIBS
    m23::core
    m23::lights
    m23::camera
  PRIVATE_LINK_LIBS
    m23::reconstruct
    m23::image
    TIFF::TIFF
    opencv_imgproc
    opencv_imgcodecs
)
if(TARGET m23::firmware_sim AND M23_FIRMWARE_ELF)
  target_link_libraries(m23_virtual_rig PRIVATE m23::firmware_sim)
  set_source_files_properties(virtual_rig.cc PROPERTIES
    COMPILE_DEFINITIONS "M23_HAVE_LIGHT_SIM;M23_FIRMWARE_ELF=\"${M23_FIRMWARE_ELF}\"")
  add_dependencies(m23_virtual_rig m23_firmware_elf)
endif()
