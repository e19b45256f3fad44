#include "capture/virtual/shot.h"

#include <fmt/format.h>
#include <tiffio.h>

#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "capture/virtual/internal/dng_writer.h"
#include "core/file_util.h"
#include "image/decode.h"

namespace m23::virtual_rig {

namespace fs = std::filesystem;

namespace {

// "key=value key=value" -> value of `key`, or "".
std::string Field(const std::string& line, const std::string& key) {
  std::istringstream in(line);
  std::string token;
  while (in >> token) {
    if (token.rfind(key + "=", 0) == 0) return token.substr(key.size() + 1);
  }
  return "";
}

}  // namespace

StatusOr<uint64_t> ParseLitMask(const std::string& state_line) {
  const std::string mask = Field(state_line, "mask");
  try {
    size_t used = 0;
    const uint64_t value = std::stoull(mask, &used, 16);
    if (used == mask.size()) return value;
  } catch (const std::exception&) {
  }
  return InvalidInput("expected 'mask=0x...' in the simulator's state line, got '" + state_line + "'");
}

StatusOr<RigState> ReadRigState(const fs::path& dir) {
  RigState state;
  const fs::path lights = dir / "lights.state";
  auto text = ReadTextFile(lights);
  if (!text.ok()) {
    return NotFound("virtual rig: cannot read " + lights.string() +
                    " (is the firmware simulator running?): " + text.status().message());
  }
  auto mask = ParseLitMask(*text);
  if (!mask.ok()) return InvalidInput(lights.string() + ": " + mask.status().message());
  state.lit_mask = *mask;
  const std::string steps = Field(*text, "stage");
  try {
    size_t used = 0;
    state.turntable_steps = std::stoll(steps, &used);
    if (used != steps.size()) throw std::invalid_argument(steps);
  } catch (const std::exception&) {
    return InvalidInput(lights.string() + ": expected 'stage=STEPS' (the turntable's position), got '" + *text + "'");
  }
  return state;
}

StatusOr<RigState> ReadShotState(const fs::path& dng) {
  TIFF* tif = TIFFOpen(dng.c_str(), "r");
  if (!tif) return InvalidInput(dng.string() + ": cannot open as TIFF/DNG");
  char* text = nullptr;
  std::string description;
  if (TIFFGetField(tif, TIFFTAG_IMAGEDESCRIPTION, &text) == 1 && text) description = text;
  TIFFClose(tif);
  if (description.rfind("merge23d virtual rig:", 0) != 0) {
    return InvalidInput(dng.string() + ": no virtual rig state in its ImageDescription");
  }
  RigState state;
  M23_ASSIGN_OR_RETURN(state.lit_mask, ParseLitMask(description));
  try {
    state.turntable_steps = std::stoll(Field(description, "stage"));
  } catch (const std::exception&) {
    return InvalidInput(dng.string() + ": no 'stage=' in '" + description + "'");
  }
  return state;
}

StatusOr<double> ParseShutterSpeed(const std::string& value) {
  std::string v = value;
  if (!v.empty() && v.back() == 's') v.pop_back();
  try {
    size_t used = 0;
    double seconds = 0;
    if (const size_t slash = v.find('/'); slash != std::string::npos) {
      const double num = std::stod(v.substr(0, slash), &used);
      if (used != slash) throw std::invalid_argument(v);
      const std::string den_text = v.substr(slash + 1);
      const double den = std::stod(den_text, &used);
      if (used != den_text.size() || den <= 0) throw std::invalid_argument(v);
      seconds = num / den;
    } else {
      seconds = std::stod(v, &used);
      if (used != v.size()) throw std::invalid_argument(v);
    }
    if (!(seconds > 0) || !std::isfinite(seconds)) throw std::invalid_argument(v);
    return seconds;
  } catch (const std::exception&) {
    return InvalidInput("shutter speed '" + value + "': expected e.g. 1/60, 0.5 or 2s");
  }
}

StatusOr<ShotRequest> ShotRequestFromEnvironment(const std::map<std::string, std::string>& env,
                                                 const fs::path& rig_dir) {
  ShotRequest request;
  M23_ASSIGN_OR_RETURN(request.state, ReadRigState(rig_dir));
  auto get = [&](const std::string& key) -> std::string {
    const auto it = env.find(key);
    return it == env.end() ? "" : it->second;
  };
  if (const std::string shot = get("M23_VCAM_SHOT"); !shot.empty()) {
    try {
      request.shot = std::stoull(shot);
    } catch (const std::exception&) {
      return InvalidInput("M23_VCAM_SHOT: expected a shot number, got '" + shot + "'");
    }
  }
  request.raw = get("M23_VCAM_RAW") != "0";
  request.jpeg = get("M23_VCAM_JPEG") == "1";
  if (!request.raw && !request.jpeg) request.raw = true;
  if (const std::string shutter = get("M23_VCAM_SHUTTERSPEED"); !shutter.empty()) {
    M23_ASSIGN_OR_RETURN(request.exposure_s, ParseShutterSpeed(shutter));
  }
  if (const std::string iso = get("M23_VCAM_ISO"); !iso.empty()) {
    try {
      request.iso = std::stod(iso);
    } catch (const std::exception&) {
      return InvalidInput("M23_VCAM_ISO: expected a number, got '" + iso + "'");
    }
    if (!(request.iso > 0)) return InvalidInput("M23_VCAM_ISO: expected > 0, got '" + iso + "'");
  }
  return request;
}

Status WriteShot(const VirtualScene& scene, const ShotRequest& request, const fs::path& out_dir,
                 const std::string& stem) {
  const VirtualSceneOptions& o = scene.options();
  const cv::Mat radiance = scene.RenderRadianceAt(TurntablePoseAtSteps(scene.options(), request.state.turntable_steps),
                                                  request.state.lit_mask);
  // ISO scales the gain: the same exposure at ISO 200 gives twice the counts.
  const cv::Mat counts = scene.Expose(radiance, request.exposure_s * request.iso / 100.0, request.shot);
  if (request.raw) {
    DngSpec spec;
    spec.width = counts.cols;
    spec.height = counts.rows;
    spec.samples = 3;
    spec.pixels.resize(static_cast<size_t>(counts.total()) * 3);
    for (int y = 0; y < counts.rows; ++y) {
      const auto* row = counts.ptr<cv::Vec3w>(y);
      for (int x = 0; x < counts.cols; ++x) {
        const size_t i = (static_cast<size_t>(y) * counts.cols + x) * 3;
        spec.pixels[i] = row[x][2];  // R, G, B in the file; B, G, R in OpenCV
        spec.pixels[i + 1] = row[x][1];
        spec.pixels[i + 2] = row[x][0];
      }
    }
    spec.description = "merge23d virtual rig: mask=0x" + fmt::format("{:x}", request.state.lit_mask) +
                       " stage=" + std::to_string(request.state.turntable_steps);
    spec.black_level = o.black_level;
    spec.white_level = static_cast<uint32_t>(o.white_level);
    spec.exposure_s = request.exposure_s;
    spec.iso = static_cast<uint16_t>(std::lround(request.iso));
    spec.model = "Virtual DSLR";
    M23_RETURN_IF_ERROR(WriteDng(out_dir / (stem + ".dng"), spec));
  }
  if (request.jpeg || request.png) {
    // As a camera's JPEG engine: black subtracted, scaled to the white level, sRGB curve.
    cv::Mat jpeg(counts.size(), CV_8UC3);
    const double range = o.white_level - o.black_level;
    for (int y = 0; y < counts.rows; ++y) {
      const auto* in = counts.ptr<cv::Vec3w>(y);
      auto* out = jpeg.ptr<cv::Vec3b>(y);
      for (int x = 0; x < counts.cols; ++x) {
        for (int c = 0; c < 3; ++c) {
          const double linear = std::clamp((in[x][c] - o.black_level) / range, 0.0, 1.0);
          const double encoded = linear <= 0.0031308 ? 12.92 * linear : 1.055 * std::pow(linear, 1 / 2.4) - 0.055;
          out[x][c] = static_cast<uint8_t>(std::lround(255 * encoded));
        }
      }
    }
    if (request.jpeg) {
      const fs::path path = out_dir / (stem + ".jpg");
      if (!cv::imwrite(path.string(), jpeg, {cv::IMWRITE_JPEG_QUALITY, 95})) {
        return IoError("virtual rig: cannot write " + path.string());
      }
    }
    if (request.png && !cv::imwrite((out_dir / (stem + ".png")).string(), jpeg)) {
      return IoError("virtual rig: cannot write " + (out_dir / (stem + ".png")).string());
    }
  }
  return Status::Ok();
}

}  // namespace m23::virtual_rig
