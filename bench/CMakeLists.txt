# bench: benchmarks run by `merge23d bench ...`; each prints a ratio against a reference measured
# in the same run.
m23_add_library(NAME bench
  SRCS
    align_bench.cc
    render_bench.cc
  PUBLIC_LINK_LIBS
    m23::core
    m23::reconstruct
  PRIVATE_LINK_LIBS
    embree
    opencv_core
)
