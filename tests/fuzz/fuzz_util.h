// What the libFuzzer harnesses share: a private folder per fuzzing process for the readers that
// take a path, and the rule that a reader's "ok" must mean a valid result.
#pragma once

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

namespace m23::fuzz {

/// $TMPDIR/m23-fuzz-<pid>/, made once, removed when the process exits.
inline const std::filesystem::path& ScratchDir() {
  static const std::filesystem::path dir = [] {
    const std::filesystem::path d = std::filesystem::temp_directory_path() / ("m23-fuzz-" + std::to_string(::getpid()));
    std::filesystem::create_directories(d);
    std::atexit([] { std::filesystem::remove_all(ScratchDir()); });
    return d;
  }();
  return dir;
}

/// Writes `bytes` to ScratchDir()/name and returns the path.
inline std::filesystem::path WriteScratch(const std::string& name, const std::string& bytes) {
  const std::filesystem::path path = ScratchDir() / name;
  std::filesystem::create_directories(path.parent_path());
  std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes;
  return path;
}

/// A broken invariant is a finding: print it and abort, so libFuzzer keeps the input.
[[noreturn]] inline void Fail(const std::string& what) {
  std::fprintf(stderr, "fuzz invariant broken: %s\n", what.c_str());
  std::abort();
}

}  // namespace m23::fuzz
