#include "tests/testing/testing.h"

#include <unistd.h>

#include <cstdlib>
#include <vector>

namespace m23::testing {
namespace fs = std::filesystem;

fs::path SharedDataDir() {
  const char* env = std::getenv("M23_SHARED_DATA_DIR");
  if (!env) return {};
  std::error_code ec;
  if (!fs::is_directory(env, ec)) return {};
  return fs::path(env);
}

fs::path SharedDataFile(const std::string& relative) {
  const fs::path dir = SharedDataDir();
  if (dir.empty()) return {};
  std::error_code ec;
  const fs::path file = dir / relative;
  return fs::exists(file, ec) ? file : fs::path();
}

namespace {

struct Cleanup {
  std::vector<fs::path> dirs;
  ~Cleanup() {
    if (std::getenv("M23_KEEP_TEST_DIRS")) return;
    std::error_code ec;
    for (const auto& d : dirs) fs::remove_all(d, ec);
  }
};
Cleanup cleanup;

}  // namespace

fs::path MakeTempDir(const std::string& name) {
  const char* root_env = std::getenv("M23_TEST_TMP");
  const fs::path root = root_env ? fs::path(root_env) : fs::temp_directory_path() / "m23-tests";
  static int counter = 0;
  fs::path dir = root / (name + "-" + std::to_string(::getpid()) + "-" + std::to_string(counter++));
  fs::remove_all(dir);
  fs::create_directories(dir);
  cleanup.dirs.push_back(dir);
  return dir;
}

}  // namespace m23::testing
