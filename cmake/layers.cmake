# The layering, stated once (docs/development.md shows it as a table). Each m23 library lists the
# m23 libraries it may link and include; nothing else. Two checks read this file:
#  - m23_add_library (cmake/m23.cmake) refuses, at configure time, a link to an m23 library that
#    is not listed here for it, and a library that is not listed at all;
#  - the test `core/layering` (cmake/check_layers.cmake) scans every #include "module/..." of the
#    sources and fails on one that is not allowed, naming the file and line.
# From the bottom: core; image, lights; drivers (camera, light, stage over light) and reconstruct, which never see
# each other; capture; cluster (batch schedulers); pipeline and service; bench and apps on top.

set(M23_LAYER_core "")
set(M23_LAYER_image core)
set(M23_LAYER_lights core)
set(M23_LAYER_protocol "")
set(M23_LAYER_firmware_sim firmware protocol)
set(M23_LAYER_camera core)
set(M23_LAYER_light core protocol)
set(M23_LAYER_stage core light)
set(M23_LAYER_reconstruct core)
set(M23_LAYER_photometric core lights)
set(M23_LAYER_baselines core reconstruct)
set(M23_LAYER_session core image lights camera light)
set(M23_LAYER_calibration core lights)
set(M23_LAYER_virtual_rig core image lights camera reconstruct firmware_sim)
set(M23_LAYER_capture core image lights camera light stage reconstruct session calibration virtual_rig)
# The pipeline reads a session's rig profile and calibrates its lights (capture); each view's
# nominal pose comes from the session, never from the virtual rig.
set(M23_LAYER_cluster core)
set(M23_LAYER_pipeline core image lights reconstruct photometric session calibration capture cluster)
# The service knows processing only through the processor contract (a child process, its JSON).
set(M23_LAYER_service core cluster)
set(M23_LAYER_bench core image lights reconstruct photometric baselines)
set(M23_LAYER_soak_bench core camera light session firmware_sim)
set(M23_LAYER_apps core image lights camera light stage reconstruct photometric baselines session calibration
  virtual_rig capture cluster pipeline service bench soak_bench firmware_sim)

# Which library a source file belongs to, by its path from the source root (longest prefix first).
set(M23_LAYER_FOLDERS
  "firmware/protocol/=protocol"
  "firmware/sim/=firmware_sim"
  "firmware/=firmware"
  "drivers/camera/=camera"
  "drivers/light/=light"
  "drivers/stage/=stage"
  "reconstruct/photometric/=photometric"
  "reconstruct/baselines/=baselines"
  "reconstruct/=reconstruct"
  "capture/session/=session"
  "capture/calibration/=calibration"
  "capture/virtual/=virtual_rig"
  "capture/=capture"
  "bench/soak_bench=soak_bench"
  "bench/=bench"
  "core/=core"
  "image/=image"
  "lights/=lights"
  "cluster/=cluster"
  "pipeline/=pipeline"
  "service/=service"
  "apps/=apps"
)
set(M23_LAYER_firmware "")
