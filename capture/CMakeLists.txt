# capture: everything between the rig and a session on disk, in layers:
#   session/     -> m23_session     (session store: manifest, journal, frames; the sequencer)
#   calibration/ -> m23_calibration (sphere detection, light calibration, camera intrinsics)
#   virtual/     -> m23_virtual_rig (the virtual rig: rendered scene, simulated firmware, virtual camera)
# and at the top, m23_capture (rig configuration, rig doctor, the capture job) on all three.
foreach(part session calibration virtual)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${part}/CMakeLists.txt)
    add_subdirectory(${part})
  endif()
endforeach()

m23_add_library(NAME capture
  SRCS
    camera_command.cc
    capture_job.cc
    doctor.cc
    rig_config.cc
    rig_devices.cc
    session_calibration.cc
  PUBLIC_LINK_LIBS
    m23::core
    m23::image
    m23::lights
    m23::camera
    m23::light
    m23::stage
    m23::virtual_rig
    m23::session
    m23::calibration
  PRIVATE_LINK_LIBS
    m23::reconstruct
)
