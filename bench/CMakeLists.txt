# bench: benchmarks run by `merge23d bench ...`; each prints a ratio against a reference measured
# in the same run.
m23_add_library(NAME bench
  SRCS
    align_bench.cc
    paper_bench.cc
    ps_bench.cc
    render_bench.cc
  PUBLIC_LINK_LIBS
    m23::core
    m23::reconstruct
  PRIVATE_LINK_LIBS
    m23::baselines
    m23::photometric
    m23::image
    embree
    opencv_core
    opencv_imgcodecs
)

# The soak needs the firmware in simavr (bench soak is there only when it is built).
if(TARGET m23::firmware_sim AND M23_FIRMWARE_ELF)
  m23_add_library(NAME soak_bench
    SRCS soak_bench.cc
    PUBLIC_LINK_LIBS m23::core
    PRIVATE_LINK_LIBS m23::session m23::camera m23::light m23::firmware_sim opencv_imgcodecs)
  target_compile_definitions(m23_soak_bench PRIVATE M23_FIRMWARE_ELF="${M23_FIRMWARE_ELF}")
endif()
