# pipeline: headless processing of stored sessions (merge23d process) and its HTML report.
# The report's 3D viewer script (pipeline/web/), embedded as a string constant.
set(M23_REPORT_ASSETS ${CMAKE_CURRENT_BINARY_DIR}/report_assets.cc)
m23_embed_files(OUTPUT ${M23_REPORT_ASSETS} FUNCTION ReportAssets HEADER pipeline/internal/report_assets.h
  BASE ${CMAKE_CURRENT_SOURCE_DIR}/web FILES viewer.js)

m23_add_library(NAME pipeline
  SRCS
    batch.cc
    process.cc
    ps_files.cc
    internal/report.cc
    ${M23_REPORT_ASSETS}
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
