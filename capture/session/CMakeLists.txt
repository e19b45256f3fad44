# capture/session: the session store (manifest, journal, frames) and the capture sequencer.
m23_add_library(NAME session
  SRCS
    journal.cc
    session.cc
    sequencer.cc
  PUBLIC_LINK_LIBS
    m23::core
    m23::image
    m23::lights
    m23::camera
    m23::light
)
