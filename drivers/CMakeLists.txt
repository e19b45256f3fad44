# drivers: device interfaces, their real implementations and in-process fakes.
#   light/  -> m23_light   (LightController over a serial line to our firmware)
#   camera/ -> m23_camera  (Camera through libgphoto2, the virtual camlib, image decoding)
#   stage/  -> m23_stage   (Turntable: the controller's stepper in degrees)
foreach(part light camera stage)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${part}/CMakeLists.txt)
    add_subdirectory(${part})
  endif()
endforeach()
