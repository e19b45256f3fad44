m23_add_test(NAME core/status SRCS status_test.cc LINK_LIBS m23::core)
m23_add_test(NAME core/config SRCS config_test.cc options_test.cc LINK_LIBS m23::core)
m23_add_test(NAME core/file_util SRCS file_util_test.cc base64_test.cc LINK_LIBS m23::core)
m23_add_test(NAME core/subprocess SRCS subprocess_test.cc LINK_LIBS m23::core)
m23_add_test(NAME core/geometry SRCS geometry_test.cc camera_test.cc LINK_LIBS m23::core)
m23_add_test(NAME core/mesh SRCS mesh_test.cc LINK_LIBS m23::core)
m23_add_test(NAME core/mesh_io SRCS mesh_io_test.cc ply_test.cc LINK_LIBS m23::core)
m23_add_test(NAME core/image_io SRCS image_io_test.cc large_mat_test.cc heap_retention_test.cc LINK_LIBS m23::core)
m23_add_test(NAME core/raycaster SRCS raycaster_test.cc LINK_LIBS m23::core)
m23_add_test(NAME core/smoothing SRCS smoothing_test.cc LINK_LIBS m23::core)

# The layering of cmake/layers.cmake holds for every include of the sources, and the check finds a
# crossing: a generated tree where the service includes the session store.
add_test(NAME core/layering
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -P ${PROJECT_SOURCE_DIR}/cmake/check_layers.cmake)
set(m23_layering_bad ${CMAKE_CURRENT_BINARY_DIR}/layering-bad)
file(WRITE ${m23_layering_bad}/service/x.cc "#include \"core/status.h\"\n#include \"capture/session/session.h\"\n")
file(WRITE ${m23_layering_bad}/capture/session/session.h "#include \"core/status.h\"\n")
add_test(NAME core/layering_catches
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${m23_layering_bad} -P ${PROJECT_SOURCE_DIR}/cmake/check_layers.cmake)
# ... and an include of another folder's internal header (reconstruct/internal/ from the pipeline).
set(m23_internal_bad ${CMAKE_CURRENT_BINARY_DIR}/internal-bad)
file(WRITE ${m23_internal_bad}/pipeline/y.cc "#include \"reconstruct/internal/enhancement_costs.h\"\n")
file(WRITE ${m23_internal_bad}/reconstruct/internal/enhancement_costs.h "#include \"core/status.h\"\n")
add_test(NAME core/layering_catches_internal
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${m23_internal_bad} -P ${PROJECT_SOURCE_DIR}/cmake/check_layers.cmake)
set_tests_properties(core/layering_catches_internal PROPERTIES PASS_REGULAR_EXPRESSION
  "pipeline/y.cc: includes \"reconstruct/internal/enhancement_costs.h\": a")
set_tests_properties(core/layering core/layering_catches core/layering_catches_internal PROPERTIES LABELS core TIMEOUT 60)
set_tests_properties(core/layering_catches PROPERTIES
  PASS_REGULAR_EXPRESSION "service/x.cc: includes \"capture/session/session.h\"")
