# service: `merge23d serve`, the processing service (HTTP API, persistent job queue, worker pool
# running the processor as child processes). cpp-httplib and SQLite stay private.
find_package(SQLite3 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(CPP_HTTPLIB REQUIRED IMPORTED_TARGET GLOBAL cpp-httplib)

# The status page (service/web/) embedded as string constants, regenerated when a file changes.
set(M23_WEB_FILES status.html status.js status.css)
set(M23_WEB_SOURCE ${CMAKE_CURRENT_BINARY_DIR}/web_assets.cc)
m23_embed_files(OUTPUT ${M23_WEB_SOURCE} FUNCTION WebAssets HEADER service/internal/web_assets.h
  BASE ${CMAKE_CURRENT_SOURCE_DIR}/web FILES ${M23_WEB_FILES})

m23_add_library(NAME service
  SRCS
    job.cc
    internal/job_store.cc
    internal/paths.cc
    internal/processor.cc
    internal/scheduler.cc
    internal/slurm_run.cc
    service.cc
    ${M23_WEB_SOURCE}
  PUBLIC_LINK_LIBS
    m23::core
    m23::cluster
  PRIVATE_LINK_LIBS
    SQLite::SQLite3
    PkgConfig::CPP_HTTPLIB
    tomlplusplus::tomlplusplus
    Threads::Threads
)
