# m23_lights: the one light model (how a light is fired, direction or position, intensity) and its
# files (lights.json, RTI .lp, counted directions, DiLiGenT). Below capture and reconstruct.
m23_add_library(NAME lights
  SRCS
    led_ring.cc
    lights.cc
  PUBLIC_LINK_LIBS
    m23::core
)
