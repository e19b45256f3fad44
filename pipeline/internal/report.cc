#include "pipeline/internal/report.h"

#include <fmt/format.h>

#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "core/file_util.h"
#include "core/image_io.h"
#include "core/json.h"
#include "core/mesh_io.h"
#include "core/raycaster.h"
#include "lights/lights.h"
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

Json StampMetrics(const fs::path& run_dir, const std::string& step) {
  auto stamp = ReadJsonFile(run_dir / step / "stamp.json");
  return stamp.ok() ? stamp->value("metrics", Json::object()) : Json::object();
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

}  // namespace

Status WriteReport(const ReportInputs& in, const fs::path& out) {
  const fs::path img = out / "img";
  M23_RETURN_IF_ERROR(EnsureDirectory(img));
  std::ostringstream html;
  html << "<!doctype html><html><head><meta charset='utf-8'><title>merge23d report " << Escape(in.session_id)
       << "</title><style>body{font-family:sans-serif;background:#111;color:#ddd;margin:2em}"
          "img{max-width:380px;margin:4px;border:1px solid #333}td,th{padding:2px 8px;text-align:left}"
          "h2{border-bottom:1px solid #444}pre{background:#1b1b1b;padding:8px;overflow:auto}</style></head><body>";
  html << "<h1>merge23d report</h1><p>session <b>" << Escape(in.session_id) << "</b> (" << Escape(in.session.string())
       << "), rig " << Escape(in.rig_name) << "</p>";

  // Mesh before and after, seen from view 0's aligned pose.
  auto coarse = ReadMesh(in.run_dir / "align" / "coarse.ply");
  auto enhanced = ReadMesh(in.run_dir / "merge" / "enhanced.ply");
  auto poses = ReadJsonFile(in.run_dir / "align" / "poses.json");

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
            const RenderedView r = (*caster)->Render(*intrinsics, *pose);
            cv::Mat overlay;
            cv::addWeighted(NormalsPicture(r.normals, r.mask), 0.5, NormalsPicture(map->normals, map->mask), 0.5, 0,
                            overlay);
            M23_RETURN_IF_ERROR(WriteImage(img / (name + "_overlay.png"), overlay(crop)));
            html << "<img src='img/" << name
                 << "_overlay.png' title='alignment: the coarse mesh rendered at the aligned pose over the "
                    "photometric normals'>";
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
      html << "<p>normals, albedo, alignment overlay (rendered coarse normals blended over the photometric ones)</p>";
    }
    html << "<h3>calibrated lights</h3>" << LightsSvg(in.run_dir / "calibrate" / name / "lights.json");
  }

  html << "<h2>mesh</h2>";
  if (fs::exists(img / "coarse_shaded.png")) html << "<img src='img/coarse_shaded.png' title='coarse'>";
  if (fs::exists(img / "enhanced_shaded.png")) html << "<img src='img/enhanced_shaded.png' title='enhanced'>";
  html << "<p>shaded renders from view " << (in.views.empty() ? "" : Escape(in.views[0])) << ": coarse, enhanced</p>";
  if (!in.truth_dir.empty() && coarse.ok() && enhanced.ok()) {
    auto truth = ReadMesh(in.truth_dir / "object.ply");
    if (truth.ok()) {
      const double radius = BoundingSphere(truth->vertices).radius;
      auto before = VertexDistances(*coarse, *truth);
      auto after = VertexDistances(*enhanced, *truth);
      if (before.ok() && after.ok()) {
        M23_RETURN_IF_ERROR(WriteErrorHeatmap(img / "coarse_error.png", *coarse, *before, 0.001 * radius, 500, 500));
        M23_RETURN_IF_ERROR(WriteErrorHeatmap(img / "enhanced_error.png", *enhanced, *after, 0.001 * radius, 500, 500));
        html << "<img src='img/coarse_error.png'><img src='img/enhanced_error.png'><p>distance to the truth, blue 0 "
                "to red at 0.001 of the radius (the paper's scale): coarse, enhanced</p>";
      }
    }
  }
  html << "<h2>metrics</h2>";
  for (const char* step : {"calibrate", "ps", "align", "merge"}) {
    html << "<h3>" << step << "</h3><pre>" << Escape(DumpJson(StampMetrics(in.run_dir, step), 2)) << "</pre>";
  }
  html << "</body></html>\n";
  return WriteFileAtomic(out / "report.html", html.str());
}

}  // namespace m23
