# libFuzzer harnesses for every parser of outside input (docs/development.md, "Fuzzing").
#
# libFuzzer needs clang, and the code under test built with clang's coverage instrumentation, so
# the harnesses are built in a configuration of their own: clang, M23_FUZZ=ON, AddressSanitizer
# (scripts/build makes it in build/fuzz and builds the `fuzzers` target). The main (GCC) build
# registers each harness as a ctest test, label `fuzz`, that runs it for M23_FUZZ_SECONDS.
set(M23_FUZZERS mesh_ply mesh_obj protocol session rig_config lights job_request image_rows)

if(M23_FUZZ)
  add_custom_target(fuzzers)
  function(m23_add_fuzzer NAME)
    cmake_parse_arguments(ARG "" "" "SRCS;LINK_LIBS;DEFINES" ${ARGN})
    add_executable(fuzz_${NAME} ${ARG_SRCS})
    target_include_directories(fuzz_${NAME} PRIVATE ${PROJECT_SOURCE_DIR})
    target_compile_options(fuzz_${NAME} PRIVATE -fsanitize=fuzzer)
    target_compile_definitions(fuzz_${NAME} PRIVATE ${ARG_DEFINES})
    target_link_options(fuzz_${NAME} PRIVATE -fsanitize=fuzzer)
    target_link_libraries(fuzz_${NAME} PRIVATE ${ARG_LINK_LIBS})
    set_target_properties(fuzz_${NAME} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fuzzers)
    add_dependencies(fuzzers fuzz_${NAME})
  endfunction()
  m23_add_fuzzer(mesh_ply SRCS fuzz_mesh.cc LINK_LIBS m23::core DEFINES M23_FUZZ_MESH_EXT=".ply")
  m23_add_fuzzer(mesh_obj SRCS fuzz_mesh.cc LINK_LIBS m23::core DEFINES M23_FUZZ_MESH_EXT=".obj")
  m23_add_fuzzer(protocol SRCS fuzz_protocol.cc LINK_LIBS m23::protocol)
  m23_add_fuzzer(session SRCS fuzz_session.cc LINK_LIBS m23::session)
  m23_add_fuzzer(rig_config SRCS fuzz_rig_config.cc LINK_LIBS m23::capture)
  m23_add_fuzzer(lights SRCS fuzz_lights.cc LINK_LIBS m23::lights)
  m23_add_fuzzer(job_request SRCS fuzz_job_request.cc LINK_LIBS m23::service)
  m23_add_fuzzer(image_rows SRCS fuzz_image_rows.cc LINK_LIBS m23::image)
else()
  set(M23_FUZZ_BUILD_DIR "${CMAKE_BINARY_DIR}/fuzz" CACHE PATH "Where the clang build of the fuzzers is")
  set(M23_FUZZ_SECONDS 30 CACHE STRING "How long each fuzz test runs, seconds")
  foreach(name IN LISTS M23_FUZZERS)
    add_test(NAME fuzz/${name}
             COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/run-fuzzer ${M23_FUZZ_BUILD_DIR}/fuzzers/fuzz_${name}
                     ${M23_FUZZ_SECONDS} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name}
                     ${CMAKE_BINARY_DIR}/fuzz-work/${name})
    math(EXPR timeout "${M23_FUZZ_SECONDS} + 120")
    set_tests_properties(fuzz/${name} PROPERTIES LABELS "fuzz" TIMEOUT ${timeout})
  endforeach()
endif()
