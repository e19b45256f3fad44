# reconstruct: synthetic ground truth and evaluation now; photometric stereo, alignment, blending,
# enhancement and the baselines as they land. Solver libraries stay private.
m23_add_library(NAME reconstruct
  SRCS
    evaluation.cc
    synthetic.cc
  PUBLIC_LINK_LIBS
    m23::core
  PRIVATE_LINK_LIBS
    opencv_imgproc
)
