# service: `merge23d serve`, the processing service (HTTP API, persistent job queue, worker pool
# running the processor as child processes). cpp-httplib and SQLite stay private.
find_package(SQLite3 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(CPP_HTTPLIB REQUIRED IMPORTED_TARGET GLOBAL cpp-httplib)

m23_add_library(NAME service
  SRCS
    job.cc
    internal/job_store.cc
    internal/paths.cc
    internal/processor.cc
    internal/scheduler.cc
    internal/slurm_run.cc
    service.cc
  PUBLIC_LINK_LIBS
    m23::core
    m23::cluster
  PRIVATE_LINK_LIBS
    SQLite::SQLite3
    PkgConfig::CPP_HTTPLIB
    tomlplusplus::tomlplusplus
    Threads::Threads
)
