# capture/virtual: the virtual rig. The scene renderer (object on a turntable, mirror and matte
# spheres, LED ring), the shot writer the virtual camera runs, and the glue that starts the real
# firmware in simavr and points the real camera driver at the virtual camlib.
m23_add_library(NAME virtual_rig
  SRCS
    scene.cc
  PUBLIC_LINK_LIBS
    m23::core
  PRIVATE_LINK_LIBS
    m23::reconstruct
    opencv_imgproc
)
