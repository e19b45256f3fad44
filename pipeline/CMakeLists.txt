# pipeline: headless processing of stored sessions (merge23d process) and its HTML report.
m23_add_library(NAME pipeline
  SRCS
    process.cc
    report.cc
  PUBLIC_LINK_LIBS
    m23::core
  PRIVATE_LINK_LIBS
    m23::capture
    m23::reconstruct
    m23::photometric
    m23::camera
    opencv_imgproc
    opencv_imgcodecs
)
target_compile_definitions(m23_pipeline PRIVATE M23_VERSION="${PROJECT_VERSION}")
