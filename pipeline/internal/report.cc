#include "pipeline/internal/report.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <sstream>

#include "core/base64.h"
#include "core/check.h"
#include "core/file_util.h"
#include "core/image_io.h"
#include "core/json.h"
#include "core/mesh_io.h"
#include "core/raycaster.h"
#include "lights/lights.h"
#include "pipeline/internal/report_assets.h"
#include "reconstruct/evaluation.h"
#include "reconstruct/synthetic.h"

namespace m23 {

namespace fs = std::filesystem;

namespace {

std::string Escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '&': out += "&amp;"; break;
      case '"': out += "&quot;"; break;
      default: out += c;
    }
  }
  return out;
}

// Normals (x, y, z channels) as an 8-bit B, G, R picture: (n + 1) / 2, black where masked.
cv::Mat NormalsPicture(const cv::Mat& normals, const cv::Mat& mask) {
  cv::Mat out(normals.size(), CV_8UC3, cv::Scalar::all(0));
  for (int y = 0; y < normals.rows; ++y) {
    for (int x = 0; x < normals.cols; ++x) {
      if (!mask.at<uint8_t>(y, x)) continue;
      const cv::Vec3f n = normals.at<cv::Vec3f>(y, x);
      out.at<cv::Vec3b>(y, x) =
          cv::Vec3b(cv::saturate_cast<uint8_t>(127.5 * (n[2] + 1)), cv::saturate_cast<uint8_t>(127.5 * (-n[1] + 1)),
                    cv::saturate_cast<uint8_t>(127.5 * (n[0] + 1)));
    }
  }
  return out;
}

// A grey Lambertian render with a headlight: how the mesh's shape reads.
cv::Mat Shaded(const RenderedView& r) {
  cv::Mat out(r.normals.size(), CV_8UC1, cv::Scalar(24));
  for (int y = 0; y < r.normals.rows; ++y) {
    for (int x = 0; x < r.normals.cols; ++x) {
      if (!r.mask.at<uint8_t>(y, x)) continue;
      const cv::Vec3f n = r.normals.at<cv::Vec3f>(y, x);
      out.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(30 + 225 * std::max(0.f, -n[2]));
    }
  }
  return out;
}

// Crop of the pixels where either mask is set, with a margin.
cv::Rect Crop(const cv::Mat& mask, int margin) {
  const cv::Rect box = cv::boundingRect(mask);
  if (box.area() == 0) return cv::Rect(0, 0, mask.cols, mask.rows);
  return (box + cv::Size(2 * margin, 2 * margin) - cv::Point(margin, margin)) & cv::Rect(0, 0, mask.cols, mask.rows);
}

std::string LightsSvg(const fs::path& lights_json) {
  auto lights = ReadLightsJson(lights_json);
  if (!lights.ok()) return "<p>" + Escape(lights.status().message()) + "</p>";
  std::ostringstream svg;
  svg << "<svg width='260' height='260' viewBox='-1.1 -1.1 2.2 2.2'><circle cx='0' cy='0' r='1' fill='#222' "
         "stroke='#888' stroke-width='0.01'/>";
  for (const Light& l : lights->lights) {
    const double x = l.direction.x(), y = l.direction.y();
    // Seen from the camera: x right, y down (camera frame), on the unit disc of directions.
    svg << fmt::format("<circle cx='{:.4f}' cy='{:.4f}' r='0.035' fill='#fc3'><title>{}</title></circle>", x, y,
                       Escape(l.image));
  }
  svg << "</svg>";
  return svg.str();
}

// Per pixel, the angle between the photometric and the true normals, degrees (NaN where either
// mask is off).
cv::Mat AngularErrors(const NormalMap& ps, const NormalMap& truth) {
  cv::Mat out(ps.normals.size(), CV_32F, cv::Scalar(std::numeric_limits<float>::quiet_NaN()));
  if (truth.normals.size() != ps.normals.size()) return out;
  for (int y = 0; y < out.rows; ++y) {
    for (int x = 0; x < out.cols; ++x) {
      if (!ps.mask.at<uint8_t>(y, x) || !truth.mask.at<uint8_t>(y, x)) continue;
      const cv::Vec3f a = ps.normals.at<cv::Vec3f>(y, x), b = truth.normals.at<cv::Vec3f>(y, x);
      const double dot = std::clamp(static_cast<double>(a.dot(b)) / (cv::norm(a) * cv::norm(b) + 1e-12), -1.0, 1.0);
      out.at<float>(y, x) = static_cast<float>(std::acos(dot) * 180 / M_PI);
    }
  }
  return out;
}

// The error map in colour (JET, blue 0 to red at `red_deg`), black where there is none.
cv::Mat ErrorPicture(const cv::Mat& errors, double red_deg) {
  cv::Mat level(errors.size(), CV_8U, cv::Scalar(0));
  for (int y = 0; y < errors.rows; ++y)
    for (int x = 0; x < errors.cols; ++x) {
      const float e = errors.at<float>(y, x);
      if (!std::isnan(e)) level.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(255.0 * e / red_deg);
    }
  cv::Mat colour;
  cv::applyColorMap(level, colour, cv::COLORMAP_JET);
  for (int y = 0; y < errors.rows; ++y)
    for (int x = 0; x < errors.cols; ++x)
      if (std::isnan(errors.at<float>(y, x))) colour.at<cv::Vec3b>(y, x) = cv::Vec3b(0, 0, 0);
  return colour;
}

// A histogram of the errors as SVG: bins of `bin_deg` up to `max_deg` (the last bin holds the rest).
std::string HistogramSvg(const std::vector<double>& values, double bin_deg, double max_deg) {
  const int bins = std::max(1, static_cast<int>(std::ceil(max_deg / bin_deg)));
  std::vector<int> counts(bins, 0);
  for (double v : values) ++counts[std::min(bins - 1, static_cast<int>(v / bin_deg))];
  const int top = std::max(1, *std::max_element(counts.begin(), counts.end()));
  std::ostringstream svg;
  const double w = 300.0 / bins;
  svg << "<svg width='320' height='150' viewBox='0 0 320 150'><rect width='320' height='150' fill='#1b1b1b'/>";
  for (int b = 0; b < bins; ++b) {
    const double h = 110.0 * counts[b] / top;
    svg << fmt::format(
        "<rect x='{:.1f}' y='{:.1f}' width='{:.1f}' height='{:.1f}' fill='#6af'><title>{:g}-{:g} deg: {} "
        "pixels</title></rect>",
        10 + b * w, 120 - h, std::max(1.0, w - 1), h, b * bin_deg, (b + 1) * bin_deg, counts[b]);
  }
  svg << fmt::format(
      "<text x='10' y='140' fill='#ccc' font-size='11'>0</text><text x='270' y='140' fill='#ccc' "
      "font-size='11'>{:g} deg</text></svg>",
      max_deg);
  return svg.str();
}

// The calibrated lights of a view: each light's fit and, on a virtual session, its error against the truth.
std::string LightsTable(const fs::path& lights_json, const Json* truth_errors) {
  auto lights = ReadJsonFile(lights_json);
  if (!lights.ok() || !lights->is_object() || !(*lights)["lights"].is_array()) return "";
  std::map<int, Json> truth;
  if (truth_errors && truth_errors->is_object() && (*truth_errors)["lights"].is_array()) {
    for (const Json& l : (*truth_errors)["lights"])
      if (l.is_object() && l["channel"].is_number_integer()) truth[l["channel"].get<int>()] = l;
  }
  std::ostringstream html;
  html << "<details><summary>per light</summary><table><tr><th>channel</th><th>image</th><th>relative intensity</th>"
          "<th>matte residual</th><th>matte vs mirror, deg</th><th>flags</th>"
       << (truth.empty() ? "" : "<th>direction error, deg</th><th>intensity error</th>") << "</tr>";
  const auto number = [](const Json& j, const char* key, const char* format) -> std::string {
    return j.is_object() && j.contains(key) && j[key].is_number()
               ? fmt::format(fmt::runtime(format), j[key].get<double>())
               : "";
  };
  for (const Json& l : (*lights)["lights"]) {
    if (!l.is_object()) continue;
    const int channel = l.value("channel", -1);
    std::string flags;
    if (l.contains("flags") && l["flags"].is_array())
      for (const Json& f : l["flags"])
        flags += (flags.empty() ? "" : ", ") + (f.is_string() ? f.get<std::string>() : "");
    html << "<tr><td>" << channel << "</td><td>" << Escape(l.value("image", "")) << "</td><td>"
         << number(l, "relative_intensity", "{:.3f}") << "</td><td>" << number(l, "matte_residual", "{:.4f}")
         << "</td><td>" << number(l, "matte_mirror_angle_deg", "{:.2f}") << "</td><td>" << Escape(flags) << "</td>";
    if (!truth.empty()) {
      const Json& t = truth.count(channel) ? truth[channel] : Json();
      html << "<td>" << number(t, "direction_error_deg", "{:.3f}") << "</td><td>"
           << (t.is_object() && t.contains("intensity_error") && t["intensity_error"].is_number()
                   ? fmt::format("{:+.2f}%", 100 * t["intensity_error"].get<double>())
                   : "")
           << "</td>";
    }
    html << "</tr>";
  }
  html << "</table></details>";
  return html.str();
}

// Every step's time, parameters and metrics, from its stamp.
std::string StepsTable(const fs::path& run_dir) {
  std::ostringstream html;
  html << "<h2>steps</h2><table><tr><th>step</th><th>seconds</th><th>finished</th><th>parameters</th>"
          "<th>metrics</th></tr>";
  for (const char* step : {"calibrate", "ps", "align", "merge"}) {
    auto stamp = ReadJsonFile(run_dir / step / "stamp.json");
    if (!stamp.ok() || !stamp->is_object()) {
      html << "<tr><td>" << step << "</td><td colspan='4'>no stamp</td></tr>";
      continue;
    }
    const Json params = stamp->value("parameters", Json::object());
    html << "<tr><td>" << step << "</td><td>"
         << ((*stamp)["seconds"].is_number() ? fmt::format("{:.1f}", (*stamp)["seconds"].get<double>()) : "")
         << "</td><td>" << Escape(stamp->value("finished", "")) << "</td><td>"
         << (params.empty() ? std::string("none")
                            : "<details><summary>" + std::to_string(params.size()) + " tables</summary><pre>" +
                                  Escape(DumpJson(params, 2)) + "</pre></details>")
         << "</td><td><details><summary>metrics</summary><pre>"
         << Escape(DumpJson(stamp->value("metrics", Json::object()), 2)) << "</pre></details></td></tr>";
  }
  html << "</table>";
  return html.str();
}

// Links to every file of the run (the report's own folder aside), relative to the report.
std::string ArtifactsList(const fs::path& run_dir, const fs::path& report_dir) {
  std::vector<std::pair<std::string, uintmax_t>> files;
  std::error_code ec;
  for (fs::recursive_directory_iterator it(run_dir, fs::directory_options::skip_permission_denied, ec), end;
       !ec && it != end; it.increment(ec)) {
    if (it->path() == report_dir) {
      it.disable_recursion_pending();
      continue;
    }
    if (it->is_regular_file(ec) && !it->is_symlink(ec))
      files.emplace_back(it->path().lexically_relative(run_dir).generic_string(), it->file_size(ec));
  }
  std::sort(files.begin(), files.end());
  std::ostringstream html;
  html << "<h2>artifacts</h2><details><summary>" << files.size() << " files of this run</summary><ul>";
  for (const auto& [path, size] : files)
    html << "<li><a href='../" << Escape(path) << "'>" << Escape(path) << "</a> (" << size << " bytes)</li>";
  html << "</ul></details>";
  return html.str();
}

// Larger meshes are shown as decimated copies (the full ones are linked).
constexpr int kMaxDisplayFaces = 300000;

template <typename T>
std::string Base64Of(const std::vector<T>& values) {
  return Base64(std::string_view(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(T)));
}

// One mesh for the viewer: float32 positions, uint32 indices, float32 errors (when given), base64.
Json ViewerMesh(const std::string& name, const Mesh& mesh, const std::vector<double>* errors) {
  std::vector<float> positions;
  positions.reserve(3 * mesh.vertices.size());
  for (const Eigen::Vector3d& v : mesh.vertices)
    for (int k = 0; k < 3; ++k) positions.push_back(static_cast<float>(v[k]));
  std::vector<uint32_t> indices;
  indices.reserve(3 * mesh.faces.size());
  for (const Eigen::Vector3i& f : mesh.faces)
    for (int k = 0; k < 3; ++k) indices.push_back(static_cast<uint32_t>(f[k]));
  Json json = {{"name", name},
               {"positions", Base64Of(positions)},
               {"indices", Base64Of(indices)},
               {"vertices", mesh.vertices.size()},
               {"faces", mesh.faces.size()}};
  if (errors) {
    std::vector<float> e(errors->begin(), errors->end());
    json["errors"] = Base64Of(e);
  }
  return json;
}

// The `q` quantile of `values` (0 when empty).
double Quantile(std::vector<double> values, double q) {
  if (values.empty()) return 0;
  const size_t k = std::min(values.size() - 1, static_cast<size_t>(q * static_cast<double>(values.size())));
  std::nth_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(k), values.end());
  return values[k];
}

// Each vertex's distance to the truth, of both meshes (when the truth is known), and the error
// shown red by the viewer and the heatmaps alike: the coarse mesh's 95th percentile.
struct TruthErrors {
  const Mesh* truth = nullptr;
  std::vector<double> coarse, enhanced;
  double scale = 0;
};

// The errors of `shown` (a display copy of `full`, whose errors are `full_errors`): those, unless
// the copy was decimated.
StatusOr<std::vector<double>> ShownErrors(const Mesh& shown, const Mesh& full, const std::vector<double>& full_errors,
                                          const Mesh& truth) {
  if (shown.faces.size() == full.faces.size()) return full_errors;
  return VertexDistances(shown, truth);
}

// The 3D comparison: meshes.js, viewer.js and three.js next to the report, and its HTML.
StatusOr<std::string> WriteViewer(const ReportInputs& in, const Mesh& coarse, const Mesh& enhanced,
                                  const TruthErrors& errors, const std::optional<Rigid3d>& view_pose, double radius,
                                  const fs::path& out) {
  const fs::path three = in.three_js_dir / "three.min.js";
  const fs::path orbit = in.three_js_dir / "examples" / "js" / "controls" / "OrbitControls.js";
  std::error_code ec;
  if (!fs::is_regular_file(three, ec) || !fs::is_regular_file(orbit, ec)) {
    return "<p>The 3D viewer needs three.js (Debian's libjs-three, which scripts/install-deps installs): " +
           Escape(three.string()) + " was not found.</p>";
  }
  M23_RETURN_IF_ERROR(EnsureDirectory(out / "js"));
  for (const fs::path& file : {three, orbit}) {
    fs::copy_file(file, out / "js" / file.filename(), fs::copy_options::overwrite_existing, ec);
    if (ec)
      return IoError((out / "js" / file.filename()).string() + ": cannot copy " + file.string() + ": " + ec.message());
  }
  const EmbeddedFile* viewer = FindEmbeddedFile(ReportAssets(), "viewer.js");
  M23_CHECK(viewer != nullptr) << "viewer.js is not embedded";
  M23_RETURN_IF_ERROR(WriteFileAtomic(out / "viewer.js", std::string(viewer->text)));

  const Mesh shown_coarse = SimplifiedMesh(coarse, kMaxDisplayFaces);
  const Mesh shown_enhanced = SimplifiedMesh(enhanced, kMaxDisplayFaces);
  std::optional<std::vector<double>> coarse_errors, enhanced_errors;
  if (errors.truth && errors.scale > 0) {
    auto a = ShownErrors(shown_coarse, coarse, errors.coarse, *errors.truth);
    auto b = ShownErrors(shown_enhanced, enhanced, errors.enhanced, *errors.truth);
    if (a.ok() && b.ok()) {
      coarse_errors = std::move(*a);
      enhanced_errors = std::move(*b);
    }
  }
  const Sphere bounds = BoundingSphere(coarse.vertices);
  // From the first view's side when its pose is known (camera frame: x right, y down, z forward),
  // at the distance where the object fills the viewer's 30-degree field (radius / sin(15 deg), and
  // a margin).
  const double distance = 4.3 * bounds.radius;
  Eigen::Vector3d direction(0, 0, 1);
  Eigen::Vector3d up(0, 1, 0);
  if (view_pose) {
    const Rigid3d world_from_cam = view_pose->Inverse();
    const Eigen::Vector3d centre = world_from_cam * Eigen::Vector3d::Zero();
    if ((centre - bounds.center).norm() > 0) direction = (centre - bounds.center).normalized();
    up = -(world_from_cam.rotation * Eigen::Vector3d::UnitY());
  }
  const Eigen::Vector3d position = bounds.center + distance * direction;
  const bool has_errors = coarse_errors.has_value();
  const double scale = errors.scale;
  Json data = {{"scale", scale},
               {"camera",
                {{"position", {position.x(), position.y(), position.z()}},
                 {"target", {bounds.center.x(), bounds.center.y(), bounds.center.z()}},
                 {"up", {up.x(), up.y(), up.z()}}}},
               {"meshes",
                {ViewerMesh("coarse", shown_coarse, has_errors ? &*coarse_errors : nullptr),
                 ViewerMesh("enhanced", shown_enhanced, has_errors ? &*enhanced_errors : nullptr)}}};
  M23_RETURN_IF_ERROR(WriteFileAtomic(out / "meshes.js", "window.M23_MESHES = " + data.dump() + ";\n"));

  std::ostringstream html;
  html << "<h2>3D comparison</h2><div id='viewer'><div class='viewer-frame'><canvas></canvas>"
          "<div class='divider'></div></div><div class='viewer-controls'>"
          "<label>coarse <input class='split' type='range' min='0' max='100' value='50'> enhanced</label>";
  if (has_errors) {
    html << fmt::format(
        "<label><input class='heat' type='checkbox' checked> distance to the truth</label>"
        "<span class='legend'><span>0</span><span class='ramp'></span><span>{:.3g} ({:.2g}% of the radius, the coarse "
        "mesh's 95th percentile) and above</span></span>",
        scale, radius > 0 ? 100 * scale / radius : 0.0);
  }
  html << "</div><p class='viewer-status'>loading the 3D viewer...</p>";
  html << fmt::format(
      "<p>Shown: coarse {} faces, enhanced {} faces{}. Full meshes: <a href='../align/coarse.ply'>coarse.ply</a>, "
      "<a href='../merge/enhanced.ply'>enhanced.ply</a>.</p></div>",
      shown_coarse.faces.size(), shown_enhanced.faces.size(),
      (shown_coarse.faces.size() < coarse.faces.size() || shown_enhanced.faces.size() < enhanced.faces.size())
          ? " (decimated for display)"
          : "");
  html << "<script src='js/three.min.js'></script><script src='js/OrbitControls.js'></script>"
          "<script src='meshes.js'></script><script src='viewer.js'></script>";
  return html.str();
}

}  // namespace

Status WriteReport(const ReportInputs& in, const fs::path& out) {
  const fs::path img = out / "img";
  M23_RETURN_IF_ERROR(EnsureDirectory(img));
  std::ostringstream html;
  html << "<!doctype html><html><head><meta charset='utf-8'><title>merge23d report " << Escape(in.session_id)
       << "</title><style>body{font-family:sans-serif;background:#111;color:#ddd;margin:2em}"
          "img{max-width:380px;margin:4px;border:1px solid #333}td,th{padding:2px 8px;text-align:left}"
          "h2{border-bottom:1px solid #444}pre{background:#1b1b1b;padding:8px;overflow:auto}"
          ".viewer-frame{position:relative;width:900px;max-width:100%;height:600px}"
          ".viewer-frame canvas{width:100%;height:100%;display:block;border:1px solid #333}"
          ".divider{position:absolute;top:0;bottom:0;left:50%;width:2px;background:#eee;opacity:.6;pointer-events:none}"
          ".viewer-controls{margin:6px 0}.viewer-controls label{margin-right:1.5em}"
          ".legend span{vertical-align:middle;margin:0 4px}.ramp{display:inline-block;width:160px;height:12px;"
          "background:linear-gradient(90deg,#2640d9,#1abfe6,#33cc4d,#f2d933,#d9261a)}</style></head><body>";
  html << "<h1>merge23d report</h1><p>session <b>" << Escape(in.session_id) << "</b> (" << Escape(in.session.string())
       << "), rig " << Escape(in.rig_name) << "</p>";

  // Mesh before and after, seen from view 0's aligned pose.
  auto coarse = ReadMesh(in.run_dir / "align" / "coarse.ply");
  auto enhanced = ReadMesh(in.run_dir / "merge" / "enhanced.ply");
  auto poses = ReadJsonFile(in.run_dir / "align" / "poses.json");
  std::optional<Mesh> truth;
  if (!in.truth_dir.empty()) {
    if (auto read = ReadMesh(in.truth_dir / "object.ply"); read.ok()) truth = std::move(*read);
  }
  const double radius = truth ? BoundingSphere(truth->vertices).radius : 0.0;
  TruthErrors errors;
  if (truth && coarse.ok() && enhanced.ok()) {
    auto before = VertexDistances(*coarse, *truth);
    auto after = VertexDistances(*enhanced, *truth);
    if (before.ok() && after.ok()) {
      errors.truth = &*truth;
      errors.coarse = std::move(*before);
      errors.enhanced = std::move(*after);
      errors.scale = Quantile(errors.coarse, 0.95);
    }
  }
  if (coarse.ok() && enhanced.ok()) {
    std::optional<Rigid3d> first_pose;
    const std::string key = ViewDirName(0);
    if (poses.ok() && poses->is_object() && poses->contains(key)) {
      if (auto pose = Rigid3dFromJson((*poses)[key], "poses.json"); pose.ok()) first_pose = *pose;
    }
    M23_ASSIGN_OR_RETURN(const std::string viewer,
                         WriteViewer(in, *coarse, *enhanced, errors, first_pose, radius, out));
    html << viewer;
  }

  auto calibration = ReadJsonFile(in.run_dir / "calibrate" / "calibration.json");
  for (size_t v = 0; v < in.views.size(); ++v) {
    const std::string& name = in.views[v];
    const fs::path ps = in.run_dir / "ps" / "views" / ViewDirName(static_cast<int>(v));
    html << "<h2>view " << Escape(name) << "</h2>";
    auto map = ReadNormalMap(ps / "normals.exr", ps / "mask.png");
    if (map.ok()) {
      const cv::Rect crop = Crop(map->mask, 20);
      const cv::Mat normals_png = NormalsPicture(map->normals, map->mask)(crop);
      M23_RETURN_IF_ERROR(WriteImage(img / (name + "_normals.png"), normals_png));
      html << "<img src='img/" << name << "_normals.png' title='photometric normals'>";
      auto albedo = cv::imread((ps / "albedo_preview.png").string(), cv::IMREAD_COLOR);
      if (!albedo.empty()) {
        M23_RETURN_IF_ERROR(WriteImage(img / (name + "_albedo.png"), albedo(crop)));
        html << "<img src='img/" << name << "_albedo.png' title='albedo'>";
      }
      const std::string pose_key = ViewDirName(static_cast<int>(v));
      if (coarse.ok() && poses.ok() && poses->is_object() && poses->contains(pose_key)) {
        auto pose = Rigid3dFromJson((*poses)[pose_key], "poses.json");
        auto camera = ReadJsonFile(ps / "camera.json");
        if (pose.ok() && camera.ok()) {
          auto intrinsics = CameraIntrinsicsFromJson(camera->at("intrinsics"), "camera.json");
          auto caster = RayCaster::Create(*coarse);
          if (intrinsics.ok() && caster.ok()) {
            const auto overlay_at = [&](const Rigid3d& at, const std::string& file) -> Status {
              const RenderedView rendered = (*caster)->Render(*intrinsics, at);
              cv::Mat overlay;
              cv::addWeighted(NormalsPicture(rendered.normals, rendered.mask), 0.5,
                              NormalsPicture(map->normals, map->mask), 0.5, 0, overlay);
              return WriteImage(img / file, overlay(crop));
            };
            // Before: at the initial pose, when the session knew one.
            if (camera->value("init_known", false) && camera->contains("cam_from_world_init")) {
              if (auto init = Rigid3dFromJson((*camera)["cam_from_world_init"], "camera.json"); init.ok()) {
                M23_RETURN_IF_ERROR(overlay_at(*init, name + "_overlay_before.png"));
                html << "<img src='img/" << name
                     << "_overlay_before.png' title='before alignment: the coarse mesh rendered at the initial pose "
                        "over the photometric normals'>";
              }
            }
            M23_RETURN_IF_ERROR(overlay_at(*pose, name + "_overlay.png"));
            html << "<img src='img/" << name
                 << "_overlay.png' title='alignment: the coarse mesh rendered at the aligned pose over the "
                    "photometric normals'>";
            const RenderedView r = (*caster)->Render(*intrinsics, *pose);
            if (v == 0) {
              M23_RETURN_IF_ERROR(WriteImage(img / "coarse_shaded.png", Shaded(r)(crop)));
              if (enhanced.ok()) {
                auto enhanced_caster = RayCaster::Create(*enhanced);
                if (enhanced_caster.ok()) {
                  M23_RETURN_IF_ERROR(WriteImage(img / "enhanced_shaded.png",
                                                 Shaded((*enhanced_caster)->Render(*intrinsics, *pose))(crop)));
                }
              }
            }
          }
        }
      }
      html << "<p>normals, albedo, alignment overlays before and after (the coarse mesh's rendered normals blended "
              "over the photometric ones)</p>";
      // The photometric normals against the truth's, on a virtual session.
      const fs::path truth_view = in.truth_dir / "views" / ViewDirName(static_cast<int>(v));
      if (!in.truth_dir.empty() && fs::exists(truth_view / "normals.exr")) {
        auto truth_map = ReadNormalMap(truth_view / "normals.exr", truth_view / "mask.png");
        if (truth_map.ok()) {
          const cv::Mat errors = AngularErrors(*map, *truth_map);
          std::vector<double> values;
          for (int y = 0; y < errors.rows; ++y)
            for (int x = 0; x < errors.cols; ++x)
              if (!std::isnan(errors.at<float>(y, x))) values.push_back(errors.at<float>(y, x));
          if (!values.empty()) {
            const double p95 = Quantile(values, 0.95);
            const double red = std::max(1.0, std::ceil(p95));
            M23_RETURN_IF_ERROR(WriteImage(img / (name + "_ps_error.png"), ErrorPicture(errors, red)(crop)));
            double mean = 0;
            for (double e : values) mean += e / static_cast<double>(values.size());
            html << "<h3>photometric normals against the truth</h3><img src='img/" << name
                 << "_ps_error.png' title='angular error, blue 0 to red at " << red << " degrees'>"
                 << HistogramSvg(values, red / 20, 2 * red)
                 << fmt::format(
                        "<p>angular error: mean {:.2f}, median {:.2f}, 95th percentile {:.2f} degrees over {} "
                        "pixels (map: blue 0 to red at {:g} degrees)</p>",
                        mean, Quantile(values, 0.5), p95, values.size(), red);
          }
        }
      }
    }
    html << "<h3>calibrated lights</h3>" << LightsSvg(in.run_dir / "calibrate" / name / "lights.json");
    const Json* truth_errors = nullptr;
    if (calibration.ok() && calibration->is_object() && (*calibration)["views"].is_array() &&
        v < (*calibration)["views"].size() && (*calibration)["views"][v].is_object() &&
        (*calibration)["views"][v].contains("truth_errors")) {
      truth_errors = &(*calibration)["views"][v]["truth_errors"];
    }
    html << LightsTable(in.run_dir / "calibrate" / name / "lights.json", truth_errors);
  }

  html << "<h2>mesh</h2>";
  if (fs::exists(img / "coarse_shaded.png")) html << "<img src='img/coarse_shaded.png' title='coarse'>";
  if (fs::exists(img / "enhanced_shaded.png")) html << "<img src='img/enhanced_shaded.png' title='enhanced'>";
  html << "<p>shaded renders from view " << (in.views.empty() ? "" : Escape(in.views[0])) << ": coarse, enhanced</p>";
  if (errors.truth && errors.scale > 0) {
    // One scale for both, the viewer's, so neither saturates.
    const double red = errors.scale;
    M23_RETURN_IF_ERROR(WriteErrorHeatmap(img / "coarse_error.png", *coarse, errors.coarse, red, 500, 500));
    M23_RETURN_IF_ERROR(WriteErrorHeatmap(img / "enhanced_error.png", *enhanced, errors.enhanced, red, 500, 500));
    html << fmt::format(
        "<img src='img/coarse_error.png'><img src='img/enhanced_error.png'><p>distance to the truth, blue 0 to red "
        "at {:.3g} ({:.2g}% of the radius, the coarse mesh's 95th percentile): coarse, enhanced</p>",
        red, radius > 0 ? 100 * red / radius : 0.0);
  }
  html << StepsTable(in.run_dir) << ArtifactsList(in.run_dir, out);
  html << "</body></html>\n";
  return WriteFileAtomic(out / "report.html", html.str());
}

}  // namespace m23
