# Runs the real merge23d binary as a user would.
m23_add_test(NAME apps/cli SRCS cli_test.cc LINK_LIBS m23::core m23::reconstruct)
target_compile_definitions(apps_cli PRIVATE M23_BINARY="$<TARGET_FILE:merge23d>" M23_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(apps_cli merge23d)
if(TARGET m23::firmware_sim AND M23_FIRMWARE_ELF)
  target_compile_definitions(apps_cli PRIVATE M23_HAVE_LIGHT_SIM)
endif()
