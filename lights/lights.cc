#include "lights/lights.h"

#include <cmath>
#include <sstream>

#include "core/conventions.h"
#include "core/file_util.h"

namespace m23 {
namespace fs = std::filesystem;

const char* LightKindName(LightKind kind) {
  switch (kind) {
    case LightKind::kLed: return "led";
    case LightKind::kFlash: return "flash";
    case LightKind::kHandheld: return "handheld";
  }
  return "?";
}

StatusOr<LightKind> ParseLightKind(const std::string& name) {
  if (name == "led") return LightKind::kLed;
  if (name == "flash" || name == "xsync") return LightKind::kFlash;
  if (name == "handheld") return LightKind::kHandheld;
  return InvalidInput("unknown light kind '" + name + "' (led, flash or xsync, handheld)");
}

void PlaceNearLight(const Eigen::Vector3d& ray_origin, double distance, const Eigen::Vector3d& measured_at,
                    const Eigen::Vector3d& scene_centre, Light* light) {
  const Eigen::Vector3d position = ray_origin + distance * light->direction.normalized();
  light->intensity_rgb *= RadiantIntensity(1.0, position, measured_at);
  light->position = position;
  light->direction = (position - scene_centre).normalized();
}

namespace {

// A line of a text file with its 1-based number; blank lines and '#' comments are dropped.
struct TextLine {
  int number;
  std::string text;
};

StatusOr<std::vector<TextLine>> ReadLines(const fs::path& path) {
  M23_ASSIGN_OR_RETURN(std::string contents, ReadTextFile(path));
  std::vector<TextLine> lines;
  std::istringstream in(contents);
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const size_t first = line.find_first_not_of(" \t");
    if (first == std::string::npos || line[first] == '#') continue;
    lines.push_back({number, line});
  }
  return lines;
}

std::string Where(const fs::path& path, int line) {
  return path.string() + ":" + std::to_string(line);
}

// Parses exactly three finite numbers from `in`.
bool ParseVector(std::istream& in, Eigen::Vector3d* v) {
  for (int k = 0; k < 3; ++k) {
    if (!(in >> (*v)[k]) || !std::isfinite((*v)[k])) return false;
  }
  return true;
}

bool OnlySpaceLeft(std::istream& in) {
  std::string rest;
  return !(in >> rest);
}

// `v` / |v| when |v| > 1e-9, also for components so large that |v|^2 overflows (scaled by the
// largest first); false for a zero (or non-finite) vector.
bool UnitDirection(const Eigen::Vector3d& v, Eigen::Vector3d* out) {
  const double scale = v.cwiseAbs().maxCoeff();
  if (!std::isfinite(scale) || !(scale > 0)) return false;
  const Eigen::Vector3d w = v / scale;
  if (!(scale * w.norm() > 1e-9)) return false;
  *out = w.normalized();
  return true;
}

// Converts a y-up, z-toward-viewer direction (any length > 0) to a unit vector of ours.
Status ImportDirection(const Eigen::Vector3d& foreign, const std::string& where, Eigen::Vector3d* out) {
  Eigen::Vector3d unit;
  if (!UnitDirection(foreign, &unit)) return InvalidInput(where + ": light direction has zero length");
  *out = FromYUpZTowardViewer(unit);
  return Status::Ok();
}

StatusOr<int> ParseCount(const fs::path& path, const TextLine& line) {
  std::istringstream in(line.text);
  int count = 0;
  if (!(in >> count) || count <= 0 || !OnlySpaceLeft(in)) {
    return InvalidInput(Where(path, line.number) + ": expected the number of lights (a positive integer), got '" +
                        line.text + "'");
  }
  return count;
}

// The lines of a file whose first line counts the lines that follow.
StatusOr<std::vector<TextLine>> ReadCountedLines(const fs::path& path) {
  M23_ASSIGN_OR_RETURN(std::vector<TextLine> lines, ReadLines(path));
  if (lines.empty()) return InvalidInput(path.string() + ": empty light file (expected a count on the first line)");
  M23_ASSIGN_OR_RETURN(int count, ParseCount(path, lines[0]));
  if (static_cast<int>(lines.size()) - 1 != count) {
    return InvalidInput(path.string() + ": the first line announces " + std::to_string(count) + " lights but " +
                        std::to_string(lines.size() - 1) + " follow");
  }
  return lines;
}

Status CheckIntensity(const Eigen::Vector3d& intensity, const std::string& where) {
  for (int c = 0; c < 3; ++c) {
    if (!(intensity[c] > 0) || !std::isfinite(intensity[c])) {
      return InvalidInput(where + ": light intensity must be finite and > 0 in every channel");
    }
  }
  return Status::Ok();
}

}  // namespace

bool LightSet::HasPositions() const {
  if (lights.empty()) return false;
  for (const Light& light : lights) {
    if (!light.position) return false;
  }
  return true;
}

StatusOr<LightSet> ReadLightFile(const fs::path& path) {
  const std::string ext = path.extension().string();
  if (ext == ".json") return ReadLightsJson(path);
  if (ext == ".lp") return ReadRtiLp(path);
  if (path.filename() == "light_directions.txt") {
    const fs::path intensities = path.parent_path() / "light_intensities.txt";
    return ReadDiligent(path, fs::exists(intensities) ? intensities : fs::path());
  }
  return ReadCountedDirections(path);
}

StatusOr<LightSet> ReadLightsJson(const fs::path& path) {
  M23_ASSIGN_OR_RETURN(Json root, ReadJsonFile(path));
  const std::string context = path.string();
  std::string frame;
  M23_RETURN_IF_ERROR(GetJsonField(root, "frame", context, &frame));
  if (frame != kLightsFrameName) {
    return InvalidInput(context + ": field 'frame' must read \"" + std::string(kLightsFrameName) + "\", got \"" +
                        frame + "\"");
  }
  Json list;
  M23_RETURN_IF_ERROR(GetJsonField(root, "lights", context, &list));
  if (!list.is_array() || list.empty()) return InvalidInput(context + ": 'lights' must be a non-empty array");
  LightSet set;
  set.source = context;
  for (size_t i = 0; i < list.size(); ++i) {
    const std::string where = context + ": lights[" + std::to_string(i) + "]";
    const Json& entry = list[i];
    Light light;
    Eigen::Vector3d direction;
    M23_RETURN_IF_ERROR(GetJsonVector3(entry, "direction", where, &direction));
    if (!UnitDirection(direction, &light.direction)) return InvalidInput(where + ": 'direction' has zero length");
    if (entry.contains("intensity")) {
      M23_RETURN_IF_ERROR(GetJsonVector3(entry, "intensity", where, &light.intensity_rgb));
      M23_RETURN_IF_ERROR(CheckIntensity(light.intensity_rgb, where));
    }
    if (entry.contains("position")) {
      M23_RETURN_IF_ERROR(GetJsonVector3(entry, "position", where, &light.position.emplace()));
    }
    if (entry.contains("image")) {
      if (!entry["image"].is_string()) return InvalidInput(where + ": 'image' must be a string");
      light.image = entry["image"].get<std::string>();
    }
    set.lights.push_back(light);
  }
  return set;
}

Json LightsToJson(const LightSet& set) {
  Json list = Json::array();
  for (const Light& light : set.lights) {
    Json entry = {{"direction", Vector3ToJson(light.direction)}, {"intensity", Vector3ToJson(light.intensity_rgb)}};
    if (light.position) entry["position"] = Vector3ToJson(*light.position);
    if (!light.image.empty()) entry["image"] = light.image;
    list.push_back(entry);
  }
  return {{"frame", kLightsFrameName}, {"lights", list}};
}

Status WriteLightsJson(const fs::path& path, const LightSet& set) {
  return WriteJsonFile(path, LightsToJson(set));
}

StatusOr<LightSet> ReadRtiLp(const fs::path& path) {
  M23_ASSIGN_OR_RETURN(std::vector<TextLine> lines, ReadCountedLines(path));
  const int count = static_cast<int>(lines.size()) - 1;
  LightSet set;
  set.source = path.string();
  for (int i = 1; i <= count; ++i) {
    std::istringstream in(lines[i].text);
    Light light;
    Eigen::Vector3d foreign;
    if (!(in >> light.image) || !ParseVector(in, &foreign) || !OnlySpaceLeft(in)) {
      return InvalidInput(Where(path, lines[i].number) + ": expected 'image x y z', got '" + lines[i].text + "'");
    }
    M23_RETURN_IF_ERROR(ImportDirection(foreign, Where(path, lines[i].number), &light.direction));
    set.lights.push_back(light);
  }
  return set;
}

StatusOr<LightSet> ReadCountedDirections(const fs::path& path) {
  M23_ASSIGN_OR_RETURN(std::vector<TextLine> lines, ReadCountedLines(path));
  const int count = static_cast<int>(lines.size()) - 1;
  LightSet set;
  set.source = path.string();
  for (int i = 1; i <= count; ++i) {
    std::istringstream in(lines[i].text);
    Eigen::Vector3d foreign;
    if (!ParseVector(in, &foreign) || !OnlySpaceLeft(in)) {
      return InvalidInput(Where(path, lines[i].number) + ": expected 'x y z', got '" + lines[i].text + "'");
    }
    Light light;
    M23_RETURN_IF_ERROR(ImportDirection(foreign, Where(path, lines[i].number), &light.direction));
    set.lights.push_back(light);
  }
  return set;
}

StatusOr<LightSet> ReadDiligent(const fs::path& directions, const fs::path& intensities) {
  M23_ASSIGN_OR_RETURN(std::vector<TextLine> lines, ReadLines(directions));
  if (lines.empty()) return InvalidInput(directions.string() + ": no light directions");
  LightSet set;
  set.source = directions.string();
  for (const TextLine& line : lines) {
    std::istringstream in(line.text);
    Eigen::Vector3d foreign;
    if (!ParseVector(in, &foreign) || !OnlySpaceLeft(in)) {
      return InvalidInput(Where(directions, line.number) + ": expected 'x y z', got '" + line.text + "'");
    }
    Light light;
    M23_RETURN_IF_ERROR(ImportDirection(foreign, Where(directions, line.number), &light.direction));
    set.lights.push_back(light);
  }
  if (intensities.empty()) return set;
  M23_ASSIGN_OR_RETURN(std::vector<TextLine> rows, ReadLines(intensities));
  if (rows.size() != set.lights.size()) {
    return InvalidInput(intensities.string() + ": " + std::to_string(rows.size()) + " intensities for " +
                        std::to_string(set.lights.size()) + " directions in " + directions.string());
  }
  for (size_t i = 0; i < rows.size(); ++i) {
    std::istringstream in(rows[i].text);
    Eigen::Vector3d rgb;
    if (!ParseVector(in, &rgb) || !OnlySpaceLeft(in)) {
      return InvalidInput(Where(intensities, rows[i].number) + ": expected 'r g b', got '" + rows[i].text + "'");
    }
    M23_RETURN_IF_ERROR(CheckIntensity(rgb, Where(intensities, rows[i].number)));
    set.lights[i].intensity_rgb = rgb;
  }
  return set;
}

}  // namespace m23
