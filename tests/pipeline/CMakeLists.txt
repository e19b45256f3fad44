# merge23d process on a small virtual-rig session: end to end against the truth, skipping, a
# changed parameter, kill -9 mid-step and resume.
m23_add_test(NAME pipeline/process SRCS process_test.cc
  LINK_LIBS m23::pipeline m23::capture LABELS virtual-rig TIMEOUT 900)
target_compile_definitions(pipeline_process PRIVATE M23_MERGE23D="$<TARGET_FILE:merge23d>")
add_dependencies(pipeline_process merge23d)

# The option tables: every member in its table (bench align's too), every config key re-runs its step.
m23_add_test(NAME pipeline/option_tables SRCS options_test.cc
  LINK_LIBS m23::pipeline m23::reconstruct m23::photometric m23::session m23::bench TIMEOUT 60)

# process --all --slurm on a private single-node Slurm cluster the test starts (label slurm).
m23_add_test(NAME pipeline/slurm SRCS slurm_test.cc ../testing/slurm_cluster.cc
  LINK_LIBS m23::pipeline m23::capture LABELS slurm virtual-rig TIMEOUT 900)
target_compile_definitions(pipeline_slurm PRIVATE M23_MERGE23D="$<TARGET_FILE:merge23d>")
add_dependencies(pipeline_slurm merge23d)

# The report's 3D viewer: its files and scale, and drawn in headless Chromium (label browser).
m23_add_test(NAME pipeline/report_viewer SRCS report_viewer_test.cc ../testing/webdriver.cc
  LINK_LIBS m23::pipeline m23::core opencv_imgcodecs PkgConfig::CPP_HTTPLIB LABELS browser TIMEOUT 180)
set_tests_properties(pipeline/report_viewer PROPERTIES RUN_SERIAL TRUE)  # Chromium alone, as service/status_page

# The hand-held flash on the virtual rig against an LED-ring session of the same object.
m23_add_test(NAME pipeline/handheld SRCS handheld_test.cc
  LINK_LIBS m23::pipeline m23::capture LABELS virtual-rig TIMEOUT 600)
target_compile_definitions(pipeline_handheld PRIVATE M23_MERGE23D="$<TARGET_FILE:merge23d>")
add_dependencies(pipeline_handheld merge23d)
