foreach(part session calibration virtual)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${part}/CMakeLists.txt)
    add_subdirectory(${part})
  endif()
endforeach()

m23_add_test(NAME capture/rig_config SRCS rig_config_test.cc LINK_LIBS m23::capture)
target_compile_definitions(capture_rig_config PRIVATE M23_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# The whole chain on the virtual rig: firmware in simavr, libgphoto2 with the virtual camlib, the
# render command (merge23d itself), the sequencer, the session store; and kill -9 + --resume of the
# real command.
m23_add_test(NAME capture/virtual_session SRCS virtual_session_test.cc
  LINK_LIBS m23::capture LABELS virtual-rig camera-virtual firmware-sim TIMEOUT 600)
target_compile_definitions(capture_virtual_session PRIVATE
  M23_MERGE23D="$<TARGET_FILE:merge23d>" M23_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(capture_virtual_session merge23d)

# A disk that fills up mid-capture (a small tmpfs the test mounts; root only), then --resume.
m23_add_test(NAME capture/full_disk SRCS full_disk_test.cc
  LINK_LIBS m23::capture LABELS virtual-rig camera-virtual firmware-sim TIMEOUT 300)
target_compile_definitions(capture_full_disk PRIVATE M23_MERGE23D="$<TARGET_FILE:merge23d>")
add_dependencies(capture_full_disk merge23d)

m23_add_test(NAME capture/rig_doctor SRCS doctor_test.cc
  LINK_LIBS m23::capture LABELS virtual-rig camera-virtual firmware-sim TIMEOUT 120)
target_compile_definitions(capture_rig_doctor PRIVATE
  M23_MERGE23D="$<TARGET_FILE:merge23d>" M23_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(capture_rig_doctor merge23d)

# Near-light calibration of a captured session: the shipped two-mirror profile with its highlight
# frames, one view of 24 LEDs at 1024 x 768 (50 frames), positions against the truth.
m23_add_test(NAME capture/near_light_session SRCS near_light_session_test.cc
  LINK_LIBS m23::capture LABELS virtual-rig camera-virtual firmware-sim TIMEOUT 600)
target_compile_definitions(capture_near_light_session PRIVATE
  M23_MERGE23D="$<TARGET_FILE:merge23d>" M23_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(capture_near_light_session merge23d)
