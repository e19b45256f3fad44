# reconstruct: synthetic ground truth, evaluation, and the Merge2-3D steps (alignment, blending,
# enhancement, snapping, the merge pipeline); photometric stereo and the baselines in the
# sub-libraries below. Solver libraries stay private.
m23_add_library(NAME reconstruct
  SRCS
    alignment.cc
    blending.cc
    enhancement.cc
    evaluation.cc
    merge.cc
    pose_init.cc
    snapping.cc
    sparse_cholesky.cc
    subdivision.cc
    synthetic.cc
  PUBLIC_LINK_LIBS
    m23::core
  PRIVATE_LINK_LIBS
    opencv_imgproc
    opencv_calib3d
    Ceres::ceres
    ${CHOLMOD_LIBRARY}
)
target_include_directories(m23_reconstruct PRIVATE ${CHOLMOD_INCLUDE_DIR})

# Sub-libraries of the module, each with its own CMakeLists.txt:
#   photometric/ -> m23_photometric (photometric stereo)
#   baselines/   -> m23_baselines   (iterated screened Poisson, iterated Nehab et al. 2005)
foreach(part photometric baselines)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${part}/CMakeLists.txt)
    add_subdirectory(${part})
  endif()
endforeach()
