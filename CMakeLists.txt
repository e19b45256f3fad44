cmake_minimum_required(VERSION 3.25)
project(merge23d VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

option(M23_WERROR "Treat compiler warnings as errors (on in CI)" OFF)
option(M23_BUILD_TESTS "Build the test suite" ON)
# A clang build of the libFuzzer harnesses only (tests/fuzz/CMakeLists.txt; scripts/build makes one).
option(M23_FUZZ "Build the fuzzers: clang, coverage instrumentation and AddressSanitizer everywhere" OFF)
if(M23_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "M23_FUZZ needs clang (CC=clang CXX=clang++): libFuzzer is clang's")
  endif()
  set(M23_BUILD_TESTS OFF CACHE BOOL "" FORCE)
  add_compile_options(-fsanitize=fuzzer-no-link,address -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address)
endif()

# Where the shared real data lives (tests skip with a message when it is absent).
set(M23_SHARED_DATA_DIR "${CMAKE_SOURCE_DIR}/../shared/data" CACHE PATH "Shared real data")

include(cmake/m23.cmake)

# Third-party packages, all from Debian (scripts/install-deps).
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs calib3d)
find_package(spdlog REQUIRED)
find_package(fmt REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Open3D REQUIRED)
find_package(embree 3 REQUIRED)
find_package(Threads REQUIRED)
find_package(OpenSSL REQUIRED COMPONENTS Crypto)
# The BLAS that SuiteSparse (CHOLMOD) and Ceres link: OpenBLAS. Left to itself, FindBLAS takes
# the ATLAS that libceres-dev depends on, Debian's generic single-threaded build, and CHOLMOD's
# supernodal factorisation spends most of its time in its dsyrk and dgemm: at a million vertices
# OpenBLAS takes an enhancement step from 12.6 s to 6.7 s (docs/baselines.md, Scale).
set(BLA_VENDOR OpenBLAS)
find_package(Ceres REQUIRED)
# CHOLMOD (SuiteSparse) for Eigen's sparse Cholesky.
find_path(CHOLMOD_INCLUDE_DIR cholmod.h PATH_SUFFIXES suitesparse REQUIRED)
find_library(CHOLMOD_LIBRARY cholmod REQUIRED)

if(M23_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
endif()

add_subdirectory(core)
add_subdirectory(image)
add_subdirectory(lights)
if(EXISTS ${CMAKE_SOURCE_DIR}/firmware/CMakeLists.txt)
  add_subdirectory(firmware)
endif()
add_subdirectory(drivers)
add_subdirectory(reconstruct)
add_subdirectory(capture)
add_subdirectory(cluster)
add_subdirectory(pipeline)
add_subdirectory(service)
add_subdirectory(apps)
add_subdirectory(bench)
if(M23_BUILD_TESTS)
  add_subdirectory(tests)
endif()
if(M23_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
