#include "pipeline/ps_files.h"

#include <fnmatch.h>

#include <algorithm>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "core/file_util.h"
#include "core/image_io.h"
#include "core/json.h"
#include "core/logging.h"

namespace m23 {
namespace fs = std::filesystem;
namespace {

// A relative entry of a list: beside the list, else with leading folders dropped one at a time
// (the UW lists say psmImages/gray/gray.0.tga for files stored as gray/gray.0.tga).
fs::path ResolveEntry(const fs::path& base, const fs::path& entry) {
  if (entry.is_absolute()) return entry;
  std::vector<fs::path> parts(entry.begin(), entry.end());
  for (size_t skip = 0; skip < parts.size(); ++skip) {
    fs::path candidate = base;
    for (size_t k = skip; k < parts.size(); ++k) candidate /= parts[k];
    if (fs::exists(candidate)) return candidate;
  }
  return base / entry;
}

StatusOr<std::vector<fs::path>> Glob(const fs::path& pattern) {
  const fs::path dir = pattern.has_parent_path() ? pattern.parent_path() : fs::path(".");
  const std::string name = pattern.filename().string();
  std::error_code ec;
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    if (entry.is_regular_file() && ::fnmatch(name.c_str(), entry.path().filename().c_str(), 0) == 0) {
      files.push_back(entry.path());
    }
  }
  if (ec) return NotFound(dir.string() + ": cannot list the folder of the glob '" + pattern.string() + "'");
  std::sort(files.begin(), files.end());
  if (files.empty()) return NotFound(pattern.string() + ": no file matches");
  return files;
}

}  // namespace

StatusOr<std::vector<fs::path>> ReadImageList(const std::string& spec, fs::path* mask) {
  const fs::path path(spec);
  const std::string name = path.filename().string();
  if (name.find_first_of("*?[") != std::string::npos) return Glob(path);
  M23_ASSIGN_OR_RETURN(std::string contents, ReadTextFile(path));
  struct Entry {
    int line;
    std::string text;
  };
  std::vector<Entry> entries;
  std::istringstream in(contents);
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ' || line.back() == '\t')) line.pop_back();
    const size_t first = line.find_first_not_of(" \t");
    if (first == std::string::npos || line[first] == '#') continue;
    entries.push_back({number, line.substr(first)});
  }
  if (entries.empty()) return InvalidInput(spec + ": the image list is empty");
  size_t begin = 0, end = entries.size();
  const std::string& head = entries[0].text;
  if (std::all_of(head.begin(), head.end(), [](char c) { return std::isdigit(static_cast<unsigned char>(c)); })) {
    const size_t count = std::stoul(head);
    if (count == 0 || entries.size() - 1 < count || entries.size() - 1 > count + 1) {
      return InvalidInput(spec + ":" + std::to_string(entries[0].line) + ": the list announces " + head +
                          " images but " + std::to_string(entries.size() - 1) +
                          " entries follow (expected the images, then at most one mask)");
    }
    begin = 1;
    end = 1 + count;
  }
  const fs::path base = path.has_parent_path() ? path.parent_path() : fs::path(".");
  std::vector<fs::path> files;
  for (size_t k = begin; k < entries.size(); ++k) {
    const fs::path file = ResolveEntry(base, entries[k].text);
    if (!fs::exists(file)) {
      return NotFound(spec + ":" + std::to_string(entries[k].line) + ": " + file.string() + " does not exist");
    }
    if (k < end) {
      files.push_back(file);
    } else if (mask) {
      *mask = file;
    }
  }
  return files;
}

StatusOr<cv::Mat> ReadAnyMask(const fs::path& path, const ImageDecoder& decode) {
  if (!fs::exists(path)) return NotFound(path.string() + ": mask not found");
  cv::Mat image;
  if (decode) {
    StatusOr<LinearImage> decoded = decode(path);
    if (!decoded.ok()) return decoded.status().WithContext("mask " + path.string());
    image = decoded->image;
  } else {
    M23_ASSIGN_OR_RETURN(image, ReadImageFile(path, cv::IMREAD_UNCHANGED));
  }
  if (image.empty()) return InvalidInput(path.string() + ": cannot decode the mask");
  if (image.depth() != CV_8U && image.depth() != CV_16U)
    return InvalidInput(path.string() + ": mask must be 8 or 16 bit");
  std::vector<cv::Mat> planes;
  cv::split(image, planes);
  cv::Mat mask = cv::Mat::zeros(image.size(), CV_8UC1);
  for (const cv::Mat& plane : planes) mask |= (plane != 0);
  return mask;
}

Status RunPsCommand(const PsCommandArgs& args, std::ostream& out) {
  if (args.images.empty()) return InvalidInput("ps: --images is required");
  if (args.lights.empty()) return InvalidInput("ps: --lights is required");
  if (args.out.empty()) return InvalidInput("ps: --out is required");
  if (!args.decode) return InvalidInput("ps: no image decoder (the caller must set PsCommandArgs::decode)");
  M23_RETURN_IF_ERROR(args.options.Check());
  fs::path list_mask;
  M23_ASSIGN_OR_RETURN(std::vector<fs::path> files, ReadImageList(args.images, &list_mask));
  M23_ASSIGN_OR_RETURN(LightSet lights, ReadLightFile(args.lights));
  if (lights.size() != static_cast<int>(files.size())) {
    return InvalidInput(args.lights + ": " + std::to_string(lights.size()) + " lights but " + args.images + " lists " +
                        std::to_string(files.size()) + " images");
  }
  const fs::path mask_path = args.mask.empty() ? list_mask : fs::path(args.mask);
  cv::Mat mask;
  if (!mask_path.empty()) {
    M23_ASSIGN_OR_RETURN(mask, ReadAnyMask(mask_path, args.decode));
  }
  // Everything goes to a staging folder inside --out and moves into place only when the run has
  // succeeded: a failed run leaves a previous run's outputs as they were.
  M23_ASSIGN_OR_RETURN(StagedOutputDir staged, StagedOutputDir::Make(args.out, StagedOutputDir::Mode::kReplaceEntries));
  M23_ASSIGN_OR_RETURN(std::unique_ptr<ImageStack> stack,
                       OpenImageFiles(files, args.ambient, args.decode, staged.path(), args.options.tile_rows,
                                      args.options.threads, args.open_rows));
  if (!mask.empty() && mask.size() != cv::Size(stack->width(), stack->height())) {
    return InvalidInput(mask_path.string() + ": mask is " + std::to_string(mask.cols) + "x" +
                        std::to_string(mask.rows) + " but the images are " + std::to_string(stack->width()) + "x" +
                        std::to_string(stack->height()));
  }
  M23_ASSIGN_OR_RETURN(PsResult result, RunPhotometricStereo(*stack, lights, mask, args.options));
  stack.reset();
  M23_RETURN_IF_ERROR(WritePsOutputs(result, staged.path()));

  Json summary = {{"pixels", result.pixels},
                  {"rejected", result.rejected},
                  {"lights", result.lights},
                  {"method", args.options.method},
                  {"seconds", result.seconds},
                  {"read_seconds", result.read_seconds},
                  {"mean_inliers", result.mean_inliers},
                  {"mean_relative_residual", result.mean_residual},
                  {"usable", result.usable},
                  {"out", args.out}};
  if (!args.truth.empty()) {
    M23_ASSIGN_OR_RETURN(NormalMap truth, ReadNormalMap(args.truth));
    if (truth.normals.size() != result.normals.normals.size()) {
      return InvalidInput(args.truth + ": truth is " + std::to_string(truth.normals.cols) + "x" +
                          std::to_string(truth.normals.rows) + ", not the images' size");
    }
    const AngularErrorStats errors = CompareNormalMaps(result.normals, truth);
    summary["truth_pixels"] = errors.pixels;
    summary["mean_angular_error_deg"] = errors.mean_deg;
    summary["median_angular_error_deg"] = errors.median_deg;
    summary["p95_angular_error_deg"] = errors.p95_deg;
  }
  if (!result.usable) {
    return Failed("ps: no pixel could be solved (" + result.message + "); " + args.out + " left as it was");
  }
  M23_RETURN_IF_ERROR(WriteJsonFile(staged.path() / "ps.json", summary));
  M23_RETURN_IF_ERROR(staged.Commit());
  if (args.json) {
    out << DumpJson(summary, 2) << "\n";
  } else {
    out << result.message << "\n";
  }
  return Status::Ok();
}

}  // namespace m23
