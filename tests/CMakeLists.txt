# Test helpers shared by every module's tests.
add_library(m23_testing STATIC testing/testing.cc)
target_include_directories(m23_testing PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(m23_testing PUBLIC GTest::gtest)
add_library(m23::testing ALIAS m23_testing)

add_subdirectory(core)
add_subdirectory(drivers)
add_subdirectory(reconstruct)
add_subdirectory(capture)
add_subdirectory(apps)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/firmware/CMakeLists.txt)
  add_subdirectory(firmware)
endif()
