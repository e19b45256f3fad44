#include "drivers/camera/virtual/shot_source.h"

#include <sys/wait.h>

#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <fstream>
#include <set>

#include "core/file_names.h"
#include "drivers/camera/virtual/test_chart.h"

namespace m23::vcam {
namespace fs = std::filesystem;

bool IsRawName(const fs::path& name) {
  return HasRawExtension(name);
}

namespace {

// Keeps the files the image format asks for (RAW first), deleting the rest.
bool Filter(const std::vector<fs::path>& files, const ShotRequest& request, Shot* shot, std::string* error) {
  std::vector<fs::path> raw, jpeg;
  for (const fs::path& f : files) (IsRawName(f) ? raw : jpeg).push_back(f);
  shot->files.clear();
  std::error_code ec;
  if (request.want_raw)
    shot->files.insert(shot->files.end(), raw.begin(), raw.end());
  else
    for (const fs::path& f : raw) fs::remove(f, ec);
  if (request.want_jpeg)
    shot->files.insert(shot->files.end(), jpeg.begin(), jpeg.end());
  else
    for (const fs::path& f : jpeg) fs::remove(f, ec);
  if (shot->files.empty()) {
    *error = "the shot has no file of the requested image format";
    return false;
  }
  return true;
}

class QueueDirSource : public ShotSource {
 public:
  explicit QueueDirSource(fs::path dir) : dir_(std::move(dir)) {}

  bool Next(const ShotRequest& request, const fs::path& scratch_dir, Shot* shot, std::string* error) override {
    std::error_code ec;
    std::vector<fs::path> all;
    if (!request.preview) {
      for (const auto& entry : fs::directory_iterator(dir_, ec)) {
        const std::string name = entry.path().filename().string();
        if (entry.is_regular_file() && !name.empty() && name[0] != '.') all.push_back(entry.path());
      }
    }
    if (all.empty()) return Chart(request, scratch_dir, shot, error);
    std::sort(all.begin(), all.end());
    const fs::path stem = all.front().stem();
    std::vector<fs::path> files;
    for (const fs::path& f : all)
      if (f.stem() == stem) files.push_back(f);
    return Filter(files, request, shot, error);
  }

 private:
  // The test chart, numbered by the shot, as the shot's one file.
  static bool Chart(const ShotRequest& request, const fs::path& scratch_dir, Shot* shot, std::string* error) {
    std::error_code ec;
    fs::create_directories(scratch_dir, ec);
    const std::string jpeg = TestChartJpeg(request.shot_number);
    const fs::path path = scratch_dir / ("chart-" + std::to_string(request.shot_number) + ".jpg");
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(jpeg.data(), static_cast<std::streamsize>(jpeg.size()));
    out.close();
    if (jpeg.empty() || !out) {
      *error = "could not write the test chart to " + path.string();
      return false;
    }
    shot->files = {path};
    return true;
  }

  fs::path dir_;
};

class CommandSource : public ShotSource {
 public:
  explicit CommandSource(std::string command) : command_(std::move(command)) {}

  bool Next(const ShotRequest& request, const fs::path& scratch_dir, Shot* shot, std::string* error) override {
    std::error_code ec;
    fs::remove_all(scratch_dir, ec);
    fs::create_directories(scratch_dir, ec);
    std::string env =
        "M23_VCAM_OUT='" + scratch_dir.string() + "' M23_VCAM_SHOT=" + std::to_string(request.shot_number) +
        " M23_VCAM_RAW=" + (request.want_raw ? "1" : "0") + " M23_VCAM_JPEG=" + (request.want_jpeg ? "1" : "0") +
        " M23_VCAM_PREVIEW=" + (request.preview ? "1" : "0");
    for (const auto& [key, value] : request.settings) {
      std::string var;
      for (char c : key) var += std::isalnum(static_cast<unsigned char>(c)) ? std::toupper(c) : '_';
      std::string quoted;
      for (char c : value) quoted += (c == '\'') ? std::string("'\\''") : std::string(1, c);
      env += " M23_VCAM_" + var + "='" + quoted + "'";
    }
    // Exported, so that the command line itself can expand them (e.g. "> $M23_VCAM_OUT/a.jpg").
    const int rc = std::system(("export " + env + "; " + command_).c_str());
    if (rc == -1 || !WIFEXITED(rc) || WEXITSTATUS(rc) != 0) {
      *error = "render command '" + command_ + "' failed (status " + std::to_string(rc) + ")";
      return false;
    }
    std::vector<fs::path> files;
    for (const auto& entry : fs::directory_iterator(scratch_dir, ec))
      if (entry.is_regular_file()) files.push_back(entry.path());
    std::sort(files.begin(), files.end());
    if (files.empty()) {
      *error = "render command '" + command_ + "' wrote no file into " + scratch_dir.string();
      return false;
    }
    return Filter(files, request, shot, error);
  }

 private:
  std::string command_;
};

}  // namespace

std::unique_ptr<ShotSource> MakeQueueDirSource(fs::path queue_dir) {
  return std::make_unique<QueueDirSource>(std::move(queue_dir));
}

std::unique_ptr<ShotSource> MakeCommandSource(std::string command) {
  return std::make_unique<CommandSource>(std::move(command));
}

}  // namespace m23::vcam
