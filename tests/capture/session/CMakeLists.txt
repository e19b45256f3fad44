# Tests of capture/session: the store, the sequencer against the fakes, and kill -9 + resume.
find_package(OpenCV 4 REQUIRED COMPONENTS core imgcodecs)

# The fake rig: FakeCamera frames that show the FakeLightController's lit channel.
add_library(m23_session_test_rig STATIC fake_rig.cc)
target_include_directories(m23_session_test_rig PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_options(m23_session_test_rig PRIVATE ${M23_WARNINGS})
target_link_libraries(m23_session_test_rig PUBLIC m23::session PRIVATE m23::testing_exif opencv_imgcodecs)

m23_add_test(NAME capture/session_store SRCS session_store_test.cc
  LINK_LIBS m23::session LABELS session TIMEOUT 30)
m23_add_test(NAME capture/sequencer SRCS sequencer_test.cc
  LINK_LIBS m23_session_test_rig LABELS session TIMEOUT 30)

# A session on the fake rig in its own process, for the crash test to kill.
m23_add_executable(NAME session_crash_helper SRCS crash_helper.cc LINK_LIBS m23_session_test_rig)
m23_add_test(NAME capture/session_crash SRCS session_crash_test.cc
  LINK_LIBS m23::session LABELS session TIMEOUT 90)
target_compile_definitions(capture_session_crash PRIVATE
  M23_SESSION_CRASH_HELPER="$<TARGET_FILE:session_crash_helper>")
add_dependencies(capture_session_crash session_crash_helper)
