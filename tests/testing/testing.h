// Helpers for tests: where the shared real data is, and fresh temporary directories.
#pragma once

#include <filesystem>
#include <string>

namespace m23::testing {

/// ../shared/data beside the checkout (M23_SHARED_DATA_DIR), or empty when absent.
std::filesystem::path SharedDataDir();

/// `SharedDataDir() / relative` when that exists, else empty (the test should GTEST_SKIP with a
/// message naming the file).
std::filesystem::path SharedDataFile(const std::string& relative);

/// A new empty directory for this test (removed at exit unless M23_KEEP_TEST_DIRS is set).
std::filesystem::path MakeTempDir(const std::string& name);

}  // namespace m23::testing

/// Skips the test with a message when the shared data file is absent.
#define M23_REQUIRE_SHARED_DATA(var, relative)                                \
  const std::filesystem::path var = ::m23::testing::SharedDataFile(relative); \
  if (var.empty()) GTEST_SKIP() << "shared data " << (relative) << " not found (set M23_SHARED_DATA_DIR)"
