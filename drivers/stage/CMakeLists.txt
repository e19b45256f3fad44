# drivers/stage: the Turntable interface, the light controller's stepper driven in degrees.
m23_add_library(NAME stage
  SRCS turntable.cc
  PUBLIC_LINK_LIBS m23::core m23::light
)
