#include "core/shapes.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <opencv2/imgproc.hpp>

namespace m23 {
namespace {

Mesh Icosahedron() {
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  Mesh mesh;
  mesh.vertices = {{-1, t, 0},  {1, t, 0},  {-1, -t, 0}, {1, -t, 0}, {0, -1, t},  {0, 1, t},
                   {0, -1, -t}, {0, 1, -t}, {t, 0, -1},  {t, 0, 1},  {-t, 0, -1}, {-t, 0, 1}};
  for (auto& v : mesh.vertices) v.normalize();
  mesh.faces = {{0, 11, 5},  {0, 5, 1},  {0, 1, 7},  {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
                {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
                {3, 8, 9},   {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  return mesh;
}

}  // namespace

Mesh MakeSphere(int levels) {
  Mesh mesh = Icosahedron();
  for (int i = 0; i < levels; ++i) {
    mesh = SubdivideMidpoint(mesh);
    for (auto& v : mesh.vertices) v.normalize();
  }
  mesh.normals = mesh.vertices;
  return mesh;
}

Mesh MakeCube(int cells) {
  Mesh mesh;
  std::map<std::tuple<int, int, int>, int> index;  // integer lattice coordinates -> vertex
  auto vertex = [&](int i, int j, int k) {
    const auto key = std::make_tuple(i, j, k);
    auto it = index.find(key);
    if (it != index.end()) return it->second;
    const int id = static_cast<int>(mesh.vertices.size());
    mesh.vertices.emplace_back(2.0 * i / cells - 1, 2.0 * j / cells - 1, 2.0 * k / cells - 1);
    index.emplace(key, id);
    return id;
  };
  // Each face: a fixed axis at 0 or `cells`, two free axes; ordered so the normal points out.
  for (int axis = 0; axis < 3; ++axis) {
    for (int side = 0; side < 2; ++side) {
      const int u_axis = (axis + 1) % 3, v_axis = (axis + 2) % 3;
      for (int a = 0; a < cells; ++a) {
        for (int b = 0; b < cells; ++b) {
          int corner[4];
          const int offsets[4][2] = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
          for (int c = 0; c < 4; ++c) {
            int p[3];
            p[axis] = side * cells;
            p[u_axis] = a + offsets[c][0];
            p[v_axis] = b + offsets[c][1];
            corner[c] = vertex(p[0], p[1], p[2]);
          }
          // (u, v, axis) is right-handed, so counter-clockwise in (u, v) faces +axis.
          if (side == 1) {
            mesh.faces.emplace_back(corner[0], corner[1], corner[2]);
            mesh.faces.emplace_back(corner[0], corner[2], corner[3]);
          } else {
            mesh.faces.emplace_back(corner[0], corner[2], corner[1]);
            mesh.faces.emplace_back(corner[0], corner[3], corner[2]);
          }
        }
      }
    }
  }
  return mesh;
}

Mesh MakeBumpy(int levels) {
  Mesh mesh = MakeSphere(levels);
  const Eigen::Vector3d axes(1.3, 0.9, 0.6);
  for (auto& v : mesh.vertices) {
    const Eigen::Vector3d p = v;  // on the unit sphere
    // Relief in the sphere's parametrisation: a grid of bumps, grooves across the "wing cases",
    // and a ridge along the back; all smooth, amplitudes about 1% of the size.
    const double bumps = 0.010 * std::sin(23 * p.x() + 1.0) * std::sin(21 * p.y() + 0.5) * std::sin(19 * p.z());
    const double grooves = -0.012 * std::exp(-std::pow(std::sin(14 * std::atan2(p.y(), p.x())) / 0.35, 2));
    const double ridge = 0.015 * std::exp(-std::pow(p.y() / 0.06, 2)) * (p.z() > 0 ? 1.0 : 0.0) * p.z();
    const Eigen::Vector3d ellipsoid = p.cwiseProduct(axes);
    // Outward normal of the ellipsoid at that point.
    const Eigen::Vector3d normal = p.cwiseQuotient(axes).normalized();
    v = ellipsoid + (bumps + grooves + ridge) * normal;
  }
  mesh.normals.clear();
  ComputeVertexNormals(&mesh);
  return mesh;
}

namespace {

// The lettering: "MERGE 2-3D" twice, white on black, blurred so the engraving's walls are smooth
// slopes. Column u is the angle about the axis (0 to 2 pi), row v the height down the text band.
const cv::Mat& VaseLettering() {
  static const cv::Mat text = [] {
    // Each copy is drawn 1024 wide and squeezed into a third of the circumference, so that a view
    // sees it whole.
    cv::Mat image(256, 3072, CV_8U, cv::Scalar(0));
    const std::string line = "MERGE 2-3D";
    for (int copy = 0; copy < 2; ++copy) {
      int baseline = 0;
      const double scale = 5.4;
      const int thickness = 30;
      const cv::Size size = cv::getTextSize(line, cv::FONT_HERSHEY_DUPLEX, scale, thickness, &baseline);
      const cv::Point origin(copy * 1536 + 256 + (1024 - size.width) / 2, (256 + size.height) / 2);
      cv::putText(image, line, origin, cv::FONT_HERSHEY_DUPLEX, scale, cv::Scalar(255), thickness, cv::LINE_AA);
    }
    cv::resize(image, image, cv::Size(2048, 256), 0, 0, cv::INTER_AREA);
    cv::Mat smooth;
    cv::GaussianBlur(image, smooth, cv::Size(0, 0), 7.0);
    smooth.convertTo(smooth, CV_32F, 1.0 / 255);
    return smooth;
  }();
  return text;
}

// Bilinear sample of `image` (CV_32F) at column u, row v (wrapping in u, clamped in v).
double Sample(const cv::Mat& image, double u, double v) {
  const int w = image.cols, h = image.rows;
  v = std::clamp(v, 0.0, h - 1.001);
  u = std::fmod(std::fmod(u, w) + w, w);
  const int x0 = static_cast<int>(u), y0 = static_cast<int>(v);
  const int x1 = (x0 + 1) % w, y1 = std::min(y0 + 1, h - 1);
  const double fx = u - x0, fy = v - y0;
  return (1 - fy) * ((1 - fx) * image.at<float>(y0, x0) + fx * image.at<float>(y0, x1)) +
         fy * ((1 - fx) * image.at<float>(y1, x0) + fx * image.at<float>(y1, x1));
}

// 0 outside [lo, hi], rising smoothly to 1 over `edge` inside it.
double Window(double x, double lo, double hi, double edge) {
  const auto step = [](double t) {
    t = std::clamp(t, 0.0, 1.0);
    return t * t * (3 - 2 * t);
  };
  return step((x - lo) / edge) * step((hi - x) / edge);
}

}  // namespace

double VaseRadius(double h) {
  return std::pow(std::max(0.0, 1 - h * h), 0.35) * (0.62 + 0.28 * std::cos(3.3 * (h + 0.1)));
}

Mesh MakeVase(int levels) {
  Mesh mesh = MakeSphere(levels);
  const cv::Mat& text = VaseLettering();
  constexpr double kTextTop = 0.2, kTextBottom = -0.3;  // the lettering's band of heights
  for (auto& v : mesh.vertices) {
    const Eigen::Vector3d p = v;  // on the unit sphere
    const double h = p.y();
    const double theta = std::atan2(p.z(), p.x());
    double radius = VaseRadius(h);
    // Engraved lettering round the belly, reading left to right seen from outside.
    const double u = (M_PI - theta) / (2 * M_PI) * text.cols;
    const double row = (kTextTop - h) / (kTextTop - kTextBottom) * text.rows;
    if (row >= 0 && row <= text.rows) radius -= 0.025 * Sample(text, u, row);
    // A knurled band at the shoulder: diagonal ridges crossing in diamonds.
    const double band = Window(h, 0.38, 0.56, 0.04);
    if (band > 0) radius += 0.010 * band * std::sin(40 * theta + 60 * h) * std::sin(40 * theta - 60 * h);
    // Flutes down the foot and rings round the neck.
    radius += 0.015 * Window(h, -0.95, -0.4, 0.08) * std::cos(24 * theta);
    radius += 0.010 * Window(h, 0.62, 0.95, 0.05) * std::sin(70 * h);
    const double rho = std::hypot(p.x(), p.z());
    v = rho > 1e-12 ? Eigen::Vector3d(p.x() / rho * radius, h, p.z() / rho * radius) : Eigen::Vector3d(0, h, 0);
  }
  mesh.normals.clear();
  ComputeVertexNormals(&mesh);
  return mesh;
}

}  // namespace m23
