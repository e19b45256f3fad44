# baselines: the methods the Merge2-3D paper compares with (iterated screened Poisson, iterated
# Nehab et al. 2005) and the benchmark that runs them against ours on identical inputs.
m23_add_library(NAME baselines
  SRCS
    nehab.cc
    poisson.cc
  PUBLIC_LINK_LIBS
    m23::reconstruct
  PRIVATE_LINK_LIBS
    Open3D::Open3D
    opencv_core
    ${CHOLMOD_LIBRARY}
)
target_include_directories(m23_baselines PRIVATE ${CHOLMOD_INCLUDE_DIR})
