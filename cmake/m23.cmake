# The one place that says how a merge23d target is built.
#
#   m23_add_library(NAME core SRCS a.cc b.cc PUBLIC_LINK_LIBS ... PRIVATE_LINK_LIBS ...)
#   m23_add_executable(NAME merge23d SRCS main.cc LINK_LIBS ...)
#   m23_add_test(NAME core/status SRCS status_test.cc LINK_LIBS ... [LABELS a b] [TIMEOUT s])
#
# Libraries are named m23_<NAME>; their public headers are included as "<module>/<file>.h" from the
# source root. Hardware and solver libraries go in PRIVATE_LINK_LIBS: their headers must never be
# reachable from one of our public headers.

include(${CMAKE_CURRENT_LIST_DIR}/layers.cmake)

# Fails the configuration when library `name` links an m23 library that cmake/layers.cmake does
# not allow it, or is not in that table at all. Test helpers (under tests/) may use anything.
function(m23_check_layer name)
  string(FIND "${CMAKE_CURRENT_SOURCE_DIR}/" "${PROJECT_SOURCE_DIR}/tests/" in_tests)
  if(in_tests EQUAL 0)
    return()
  endif()
  if(NOT DEFINED M23_LAYER_${name})
    message(FATAL_ERROR "m23_${name}: not in cmake/layers.cmake; add it with the libraries it may use")
  endif()
  foreach(lib ${ARGN})
    if(lib MATCHES "^m23::(.+)$")
      set(dep ${CMAKE_MATCH_1})
      if(NOT dep IN_LIST M23_LAYER_${name})
        message(FATAL_ERROR "m23_${name} may not depend on m23_${dep} (cmake/layers.cmake allows: "
                            "${M23_LAYER_${name}})")
      endif()
    endif()
  endforeach()
endfunction()

set(M23_WARNINGS -Wall -Wextra -Wpedantic -Wno-missing-field-initializers)
if(M23_WERROR)
  list(APPEND M23_WARNINGS -Werror)
endif()

function(m23_add_library)
  cmake_parse_arguments(ARG "" "NAME" "SRCS;PUBLIC_LINK_LIBS;PRIVATE_LINK_LIBS" ${ARGN})
  m23_check_layer(${ARG_NAME} ${ARG_PUBLIC_LINK_LIBS} ${ARG_PRIVATE_LINK_LIBS})
  add_library(m23_${ARG_NAME} STATIC ${ARG_SRCS})
  target_include_directories(m23_${ARG_NAME} PUBLIC ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR}/include)
  target_compile_options(m23_${ARG_NAME} PRIVATE $<$<COMPILE_LANGUAGE:CXX>:${M23_WARNINGS}>)
  target_link_libraries(m23_${ARG_NAME} PUBLIC ${ARG_PUBLIC_LINK_LIBS} PRIVATE ${ARG_PRIVATE_LINK_LIBS})
  add_library(m23::${ARG_NAME} ALIAS m23_${ARG_NAME})
endfunction()

function(m23_add_executable)
  cmake_parse_arguments(ARG "" "NAME" "SRCS;LINK_LIBS" ${ARGN})
  m23_check_layer(apps ${ARG_LINK_LIBS})
  add_executable(${ARG_NAME} ${ARG_SRCS})
  target_compile_options(${ARG_NAME} PRIVATE ${M23_WARNINGS})
  target_link_libraries(${ARG_NAME} PRIVATE ${ARG_LINK_LIBS})
endfunction()

# Test names read module/what; the executable is named module_what.
function(m23_add_test)
  cmake_parse_arguments(ARG "" "NAME;TIMEOUT" "SRCS;LINK_LIBS;LABELS" ${ARGN})
  string(REPLACE "/" "_" exe ${ARG_NAME})
  add_executable(${exe} ${ARG_SRCS})
  set_target_properties(${exe} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  target_compile_options(${exe} PRIVATE ${M23_WARNINGS})
  target_link_libraries(${exe} PRIVATE ${ARG_LINK_LIBS} m23::testing GTest::gtest GTest::gtest_main)
  add_test(NAME ${ARG_NAME} COMMAND ${exe})
  string(REGEX MATCH "^[^/]+" module ${ARG_NAME})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 300)
  endif()
  set_tests_properties(${ARG_NAME} PROPERTIES
    LABELS "${module};${ARG_LABELS}" TIMEOUT ${ARG_TIMEOUT}
    ENVIRONMENT "M23_SHARED_DATA_DIR=${M23_SHARED_DATA_DIR};M23_TEST_TMP=${CMAKE_BINARY_DIR}/test-tmp")
endfunction()

# m23_embed_files(OUTPUT x.cc FUNCTION Name HEADER dir/x.h BASE dir FILES a.html b.js): a source
# that holds the files as string constants (cmake/embed_files.cmake), regenerated when one changes;
# HEADER declares `struct EmbeddedFile` and `const std::vector<EmbeddedFile>& Name()` in m23.
function(m23_embed_files)
  cmake_parse_arguments(ARG "" "OUTPUT;FUNCTION;HEADER;BASE" "FILES" ${ARGN})
  list(TRANSFORM ARG_FILES PREPEND ${ARG_BASE}/ OUTPUT_VARIABLE paths)
  string(REPLACE ";" "," names "${ARG_FILES}")
  add_custom_command(OUTPUT ${ARG_OUTPUT}
    COMMAND ${CMAKE_COMMAND} -DOUT=${ARG_OUTPUT} -DNAMESPACE=m23 -DFUNCTION=${ARG_FUNCTION} -DHEADER=${ARG_HEADER}
            -DFILES=${names} -DBASE=${ARG_BASE} -P ${PROJECT_SOURCE_DIR}/cmake/embed_files.cmake
    DEPENDS ${paths} ${PROJECT_SOURCE_DIR}/cmake/embed_files.cmake
    COMMENT "Embedding ${names}"
    VERBATIM)
endfunction()
