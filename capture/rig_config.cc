#include "capture/rig_config.h"

#include <cmath>
#include <numbers>
#include <set>

#include "core/config.h"
#include "core/file_util.h"

namespace m23 {

namespace fs = std::filesystem;

namespace {

// An option struct's Check() names the field; this adds the file.
Status InFile(const std::string& source, const Status& status) {
  if (status.ok()) return status;
  return Status(status.code(), source + ": " + status.message());
}

std::string TwoDigits(int i) {
  char buffer[16];
  std::snprintf(buffer, sizeof buffer, "%02d", i);
  return buffer;
}

void ReadCapture(ConfigSection s, CaptureSettings* c) {
  ReadOptionFields(s, c);
  ReadOptionFields(s, &c->frames);
  ReadDecodeOptions(s.Section("decode"), &c->frames.decode);
}

void ReadSpheres(ConfigSection s, SphereSettings* o) {
  ReadOptionFields(s, o);
  for (ConfigSection h : s.Sections("hint")) {
    SphereHint hint;
    std::string kind = "mirror";
    h.Read("kind", &kind);
    std::vector<double> center;
    h.Read("center_px", &center);
    if (center.size() == 2) {
      hint.center_px = {center[0], center[1]};
    } else if (h.Has("center_px")) {
      h.Fail("center_px", "expected [x, y] in pixels");
    } else {
      h.Fail("center_px", "required: the sphere's centre [x, y] in pixels");
    }
    h.Read("radius_px", &hint.radius_px);
    h.Read("fixed", &hint.fixed);
    if (auto parsed = ParseSphereKind(kind, "kind"); parsed.ok()) {
      hint.kind = *parsed;
    } else {
      h.Fail("kind", "expected \"mirror\" or \"matte\", got \"" + kind + "\"");
    }
    if (!(hint.radius_px > 0)) h.Fail("radius_px", "expected > 0");
    o->hints.push_back(hint);
  }
}

// `[intrinsics]`: either fx, fy, cx, cy (+ distortion), or focal_mm + sensor_width_mm (the
// principal point at the centre); width and height always.
Status ReadIntrinsics(ConfigSection s, std::optional<CameraIntrinsics>* out) {
  if (!s.present()) return Status::Ok();
  CameraIntrinsics k;
  s.Read("width", &k.width);
  s.Read("height", &k.height);
  double focal_mm = 0, sensor_width_mm = 0;
  s.Read("focal_mm", &focal_mm);
  s.Read("sensor_width_mm", &sensor_width_mm);
  s.Read("fx", &k.fx);
  s.Read("fy", &k.fy);
  k.cx = (k.width - 1) / 2.0;
  k.cy = (k.height - 1) / 2.0;
  s.Read("cx", &k.cx);
  s.Read("cy", &k.cy);
  std::vector<double> distortion;
  s.Read("distortion", &distortion);
  if (!distortion.empty()) {
    if (distortion.size() != 5) {
      s.Fail("distortion", "expected 5 values (OpenCV k1, k2, p1, p2, k3)");
    } else {
      std::copy(distortion.begin(), distortion.end(), k.distortion.begin());
    }
  }
  if (focal_mm > 0 || sensor_width_mm > 0) {
    if (!(focal_mm > 0 && sensor_width_mm > 0)) {
      s.Fail(focal_mm > 0 ? "sensor_width_mm" : "focal_mm", "focal_mm and sensor_width_mm go together (both > 0)");
    } else if (k.fx > 0) {
      s.Fail("fx", "give either fx/fy or focal_mm/sensor_width_mm, not both");
    } else {
      k.fx = k.fy = focal_mm / sensor_width_mm * k.width;
    }
  }
  if (k.fy == 0) k.fy = k.fx;
  *out = k;
  return Status::Ok();
}

}  // namespace

Status CaptureSettings::Check() const {
  M23_RETURN_IF_ERROR(CheckOptionFields(*this));
  if (!view_names.empty() && static_cast<int>(view_names.size()) != views) {
    return InvalidInput("view_names: expected one name per view (" + std::to_string(views) + "), got " +
                        std::to_string(view_names.size()));
  }
  std::set<std::string> names;
  for (const std::string& n : view_names) {
    if (n.empty() || n.find('/') != std::string::npos || n == "." || n == "..") {
      return InvalidInput("view_names: '" + n + "' is not a valid folder name");
    }
    if (!names.insert(n).second) return InvalidInput("view_names: '" + n + "' appears twice");
  }
  return frames.Check();
}

Status SphereSettings::Check() const {
  M23_RETURN_IF_ERROR(CheckOptionFields(*this));
  if (!(max_radius_px > min_radius_px)) return InvalidInput("max_radius_px: expected > min_radius_px");
  return Status::Ok();
}

StatusOr<RigConfig> ParseRigConfig(const std::string& text, const std::string& source) {
  M23_ASSIGN_OR_RETURN(auto doc, ConfigDocument::FromString(text, source));
  RigConfig rig;
  rig.source = source;
  rig.text = text;
  ConfigSection root = doc->Root();
  ConfigSection rig_section = root.Section("rig");
  rig_section.Read("name", &rig.name);
  rig_section.Read("virtual", &rig.is_virtual);

  ConfigSection camera = root.Section("camera");
  ReadCameraOptions(camera, &rig.camera);
  ConfigSection settings = camera.Section("settings");
  for (const std::string& key : settings.Keys()) {
    std::string value;
    settings.Read(key, &value);
    rig.camera_settings.emplace_back(key, value);
  }

  ConfigSection lights = root.Section("lights");
  std::string light_mode = "led";
  lights.Read("mode", &light_mode);
  double object_distance_m = 0.6;
  lights.Read("object_distance_m", &object_distance_m);
  std::vector<int> channels;
  lights.Read("channels", &channels);
  int handheld_count = 0;
  lights.Read("count", &handheld_count);
  lights.Read("trigger_channel", &rig.handheld_trigger_channel);
  ConfigSection controller = lights.Section("controller");
  rig.use_controller = controller.present() || light_mode != "handheld" || rig.handheld_trigger_channel >= 0;
  rig.controller.ReadConfig(controller);
  std::vector<LedRing> rings;
  for (ConfigSection r : lights.Sections("ring")) {
    LedRing ring;
    ring.ReadConfig(r);
    rings.push_back(ring);
  }

  rig.stage.ReadConfig(root.Section("stage"));
  ReadCapture(root.Section("capture"), &rig.capture);
  ReadSpheres(root.Section("spheres"), &rig.spheres);
  M23_RETURN_IF_ERROR(ReadIntrinsics(root.Section("intrinsics"), &rig.intrinsics));

  ConfigSection virtual_section = root.Section("virtual");
  virtual_rig::VirtualSceneOptions scene;
  if (!rings.empty()) scene.rings = rings;  // the scene's LEDs are the rig's, unless overridden
  if (virtual_section.present()) {
    M23_RETURN_IF_ERROR(virtual_rig::ReadVirtualSceneOptions(virtual_section, &scene));
    if (!virtual_section.Has("views") && root.Section("capture").Has("views")) scene.views = rig.capture.views;
  }
  M23_RETURN_IF_ERROR(doc->Finish());

  // Cross-field checks, now that every value is read.
  if (light_mode != "led" && light_mode != "xsync" && light_mode != "handheld") {
    return InvalidInput(source + ": lights.mode: expected \"led\", \"xsync\" or \"handheld\", got \"" + light_mode +
                        "\"");
  }
  M23_ASSIGN_OR_RETURN(rig.light_mode, ParseLightKind(light_mode));
  if (!(object_distance_m > 0)) return InvalidInput(source + ": lights.object_distance_m: expected > 0");
  if (rig.is_virtual) {
    if (!virtual_section.present())
      return InvalidInput(source + ": rig.virtual is true but there is no [virtual] table");
    if (rig.light_mode == LightKind::kHandheld &&
        (rig.handheld_trigger_channel < 0 || rig.handheld_trigger_channel != scene.flash_channel)) {
      return InvalidInput(source +
                          ": lights.trigger_channel: the virtual rig's hand-held flash fires through the controller: "
                          "give its channel, the same as virtual.flash_channel (" +
                          std::to_string(scene.flash_channel) + ")");
    }
    M23_RETURN_IF_ERROR(InFile(source, scene.Check()));
    if (!root.Section("capture").Has("views")) rig.capture.views = scene.views;
    if (rig.capture.views != scene.views) {
      return InvalidInput(source + ": capture.views (" + std::to_string(rig.capture.views) +
                          ") differs from virtual.views (" + std::to_string(scene.views) + ")");
    }
    if (rig.capture.views > 1 && rig.stage.kind != "controller") {
      return InvalidInput(source + ": stage.kind: the virtual rig's " + std::to_string(rig.capture.views) +
                          " views need its turntable, driven by the controller (kind = \"controller\")");
    }
    if (rig.stage.kind == "controller" && rig.stage.steps_per_rev != scene.turntable_steps_per_rev) {
      return InvalidInput(source + ": stage.steps_per_rev (" + std::to_string(rig.stage.steps_per_rev) +
                          ") differs from the simulated turntable's virtual.turntable_steps_per_rev (" +
                          std::to_string(scene.turntable_steps_per_rev) + ")");
    }
    if (rings.empty()) rings = scene.rings;
    object_distance_m = scene.object_distance_m;
    if (!rig.intrinsics) rig.intrinsics = scene.Intrinsics();
    rig.virtual_scene = scene;
  }
  M23_RETURN_IF_ERROR(InFile(source, rig.camera.Check()));
  if (rig.use_controller) M23_RETURN_IF_ERROR(InFile(source, rig.controller.Check().InTable("lights.controller")));
  M23_RETURN_IF_ERROR(InFile(source, rig.stage.Check().InTable("stage")));
  if (rig.stage.kind == "controller" && !rig.use_controller) {
    return InvalidInput(source + ": stage.kind: \"controller\" needs the light controller ([lights.controller])");
  }
  M23_RETURN_IF_ERROR(InFile(source, rig.capture.Check().InTable("capture")));
  M23_RETURN_IF_ERROR(InFile(source, rig.spheres.Check().InTable("spheres")));
  if (rig.intrinsics) {
    Status k = rig.intrinsics->Check();
    if (!k.ok()) return InvalidInput(source + ": intrinsics: " + k.message());
  }

  if (!rig.capture.highlight_shutter.empty()) {
    const std::map<std::string, std::string> settings(rig.camera_settings.begin(), rig.camera_settings.end());
    M23_RETURN_IF_ERROR(InFile(source, CheckHighlightShutter(rig.capture.highlight_shutter, settings, rig.light_mode)
                                           .WithContext("capture.highlight_shutter")));
    if (rig.spheres.mirror_count == 0) {
      return InvalidInput(source +
                          ": capture.highlight_shutter: highlight frames are for the mirror spheres, and "
                          "spheres.mirror_count is 0");
    }
  }

  // The lights, in capture order.
  if (rig.light_mode == LightKind::kHandheld) {
    if (handheld_count <= 0 || handheld_count > 1000) {
      return InvalidInput(source + ": lights.count: expected the number of flash exposures (1 to 1000), got " +
                          std::to_string(handheld_count));
    }
    if (rig.handheld_trigger_channel < -1 || rig.handheld_trigger_channel > 63) {
      return InvalidInput(source + ": lights.trigger_channel: expected a channel 0..63 (or -1: none), got " +
                          std::to_string(rig.handheld_trigger_channel));
    }
    for (int i = 0; i < handheld_count; ++i)
      rig.lights.push_back({i, "flash" + TwoDigits(i), LightKind::kHandheld, {}, {}});
    rig.object_distance_m = object_distance_m;
    return rig;
  }
  if (handheld_count != 0) return InvalidInput(source + ": lights.count: only for mode = \"handheld\"");
  if (rig.handheld_trigger_channel != -1) {
    return InvalidInput(source + ": lights.trigger_channel: only for mode = \"handheld\"");
  }
  std::map<int, Eigen::Vector3d> positions;  // channel -> LED position (ring geometry)
  for (size_t i = 0; i < rings.size(); ++i) {
    M23_RETURN_IF_ERROR(InFile(source, rings[i].Check("lights.ring[" + std::to_string(i) + "]")));
    for (int k = 0; k < rings[i].count; ++k) {
      if (!positions.emplace(rings[i].first_channel + k, rings[i].Position(k)).second) {
        return InvalidInput(source + ": lights.ring[" + std::to_string(i) + "]: channel " +
                            std::to_string(rings[i].first_channel + k) + " is on two rings");
      }
    }
  }
  if (channels.empty()) {
    for (const auto& [channel, position] : positions) channels.push_back(channel);
  }
  if (channels.empty()) {
    return InvalidInput(source +
                        ": lights: give the channels (lights.channels) or the ring geometry ([[lights.ring]])");
  }
  std::set<int> seen;
  for (int channel : channels) {
    if (channel < 0 || channel > 63) {
      return InvalidInput(source + ": lights.channels: " + std::to_string(channel) + " is not a channel (0..63)");
    }
    if (!seen.insert(channel).second) {
      return InvalidInput(source + ": lights.channels: channel " + std::to_string(channel) + " appears twice");
    }
    LightInfo light{channel, "led" + TwoDigits(channel), rig.light_mode, {}, {}};
    if (auto it = positions.find(channel); it != positions.end()) {
      light.nominal_position = it->second;
      light.nominal_direction = (it->second - Eigen::Vector3d(0, 0, object_distance_m)).normalized();
    }
    rig.lights.push_back(light);
  }
  rig.object_distance_m = object_distance_m;
  return rig;
}

std::vector<LightInfo> SessionLights(const Session& session, const RigConfig& rig) {
  std::vector<LightInfo> lights = session.lights();
  if (RecordsNominalPositions(lights)) return lights;
  for (LightInfo& light : lights) {
    for (const LightInfo& r : rig.lights) {
      if (r.channel == light.channel && r.kind == light.kind) light.nominal_position = r.nominal_position;
    }
  }
  return lights;
}

StatusOr<RigConfig> LoadRigConfig(const fs::path& path) {
  M23_ASSIGN_OR_RETURN(const std::string text, ReadTextFile(path));
  M23_ASSIGN_OR_RETURN(RigConfig rig, ParseRigConfig(text, path.string()));
  rig.source = path;
  return rig;
}

}  // namespace m23
