# bench: benchmarks run by `merge23d bench ...`; each prints a ratio against a reference measured
# in the same run.
m23_add_library(NAME bench
  SRCS
    render_bench.cc
  PUBLIC_LINK_LIBS
    m23::core
  PRIVATE_LINK_LIBS
    embree
    opencv_core
)
