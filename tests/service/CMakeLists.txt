# The processing service against a real server on a loopback port, with a fake processor that
# obeys the processor contract (docs/service.md).
m23_add_executable(NAME service_fake_processor SRCS fake_processor.cc LINK_LIBS m23::core)
set_target_properties(service_fake_processor PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)

find_package(SQLite3 REQUIRED)
m23_add_test(NAME service/parts SRCS service_parts_test.cc LINK_LIBS m23::service m23::core SQLite::SQLite3
  LABELS service TIMEOUT 60)

m23_add_test(NAME service/server SRCS service_server_test.cc
  LINK_LIBS m23::service m23::core PkgConfig::CPP_HTTPLIB LABELS service TIMEOUT 120)
target_compile_definitions(service_server PRIVATE M23_FAKE_PROCESSOR="$<TARGET_FILE:service_fake_processor>")
add_dependencies(service_server service_fake_processor)

# serve --executor slurm on a private single-node Slurm cluster the test starts (label slurm).
m23_add_test(NAME service/slurm SRCS service_slurm_test.cc ../testing/slurm_cluster.cc
  LINK_LIBS m23::service m23::core PkgConfig::CPP_HTTPLIB LABELS service slurm TIMEOUT 300)
target_compile_definitions(service_slurm PRIVATE M23_FAKE_PROCESSOR="$<TARGET_FILE:service_fake_processor>")
add_dependencies(service_slurm service_fake_processor)

# The status page in headless Chromium through ChromeDriver (label browser; Debian's chromium and
# chromium-driver from scripts/install-deps; skipped with a message where they are absent).
m23_add_test(NAME service/status_page SRCS status_page_test.cc ../testing/webdriver.cc
  LINK_LIBS m23::service m23::core PkgConfig::CPP_HTTPLIB LABELS service browser TIMEOUT 180)
target_compile_definitions(service_status_page PRIVATE M23_FAKE_PROCESSOR="$<TARGET_FILE:service_fake_processor>")
add_dependencies(service_status_page service_fake_processor)
# Chromium is several busy processes: alone, so that it does not delay the timing of other tests.
set_tests_properties(service/status_page PROPERTIES RUN_SERIAL TRUE)
