# pipeline: headless processing of stored sessions (merge23d process) and its HTML report.
m23_add_library(NAME pipeline
  SRCS
    batch.cc
    process.cc
    ps_files.cc
    internal/report.cc
  PUBLIC_LINK_LIBS
    m23::core
    m23::cluster
    m23::photometric
  PRIVATE_LINK_LIBS
    m23::capture
    m23::reconstruct
    m23::image
    m23::lights
    opencv_imgproc
    opencv_imgcodecs
)
target_compile_definitions(m23_pipeline PRIVATE M23_VERSION="${PROJECT_VERSION}")
