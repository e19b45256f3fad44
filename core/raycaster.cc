#include "core/raycaster.h"

#include <open3d/core/Tensor.h>
#include <open3d/geometry/PointCloud.h>
#include <open3d/t/geometry/RaycastingScene.h>

#include <atomic>
#include <cmath>
#include <limits>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include "core/embree_util.h"
#include "core/logging.h"
#include "core/open3d_util.h"

namespace m23 {

namespace o3c = open3d::core;

PixelSpans::PixelSpans(const cv::Rect& box)
    : y0(box.y), rows(std::max(box.height, 0), cv::Range(box.x, box.x + box.width)) {}

bool PixelSpans::Contains(int x, int y) const {
  const int i = y - y0;
  return i >= 0 && i < static_cast<int>(rows.size()) && x >= rows[i].start && x < rows[i].end;
}

int64_t PixelSpans::Count(int step) const {
  step = std::max(step, 1);
  int64_t n = 0;
  for (size_t i = 0; i < rows.size(); ++i) {
    const int y = y0 + static_cast<int>(i), begin = rows[i].start, end = rows[i].end;
    const int first = SubsampleStart(begin, y, step);
    if (first < end) n += (end - 1 - first) / step + 1;
  }
  return n;
}

namespace {

// The vertices of the convex hull of `vertices` (qhull through Open3D); the corners of their
// bounding box when qhull finds the hull degenerate (a flat mesh).
std::vector<Eigen::Vector3d> HullVertices(const std::vector<Eigen::Vector3d>& vertices) {
  try {
    InitOpen3dLogging();
    open3d::geometry::PointCloud cloud(vertices);
    const auto [hull, indices] = cloud.ComputeConvexHull();
    if (indices.size() >= 4) {
      std::vector<Eigen::Vector3d> out;
      out.reserve(indices.size());
      for (size_t i : indices) out.push_back(vertices[i]);
      return out;
    }
  } catch (const std::exception&) {  // qhull on a degenerate (e.g. planar) point set
  }
  Eigen::Vector3d lo = vertices[0], hi = vertices[0];
  for (const auto& v : vertices) {
    lo = lo.cwiseMin(v);
    hi = hi.cwiseMax(v);
  }
  std::vector<Eigen::Vector3d> corners;
  for (int c = 0; c < 8; ++c)
    corners.emplace_back(c & 1 ? hi.x() : lo.x(), c & 2 ? hi.y() : lo.y(), c & 4 ? hi.z() : lo.z());
  return corners;
}

}  // namespace

struct RayCaster::Impl {
  embree::ScenePtr scene;
  std::vector<float> positions;  // float32 copies shared by both structures
  std::vector<uint32_t> indices;
  std::unique_ptr<open3d::t::geometry::RaycastingScene> closest;  // built on first use
};

RayCaster::~RayCaster() = default;

StatusOr<std::unique_ptr<RayCaster>> RayCaster::Create(const Mesh& mesh) {
  M23_RETURN_IF_ERROR(ValidateMesh(mesh, "ray caster"));
  M23_RETURN_IF_ERROR(CheckMeshScale(mesh, "ray caster"));  // Embree asserts on coordinates beyond it
  std::unique_ptr<RayCaster> caster(new RayCaster);
  caster->mesh_ = mesh;
  if (!caster->mesh_.has_normals()) ComputeVertexNormals(&caster->mesh_);
  caster->face_normals_ = FaceNormals(caster->mesh_);
  caster->bounding_sphere_ = BoundingSphere(caster->mesh_.vertices);
  caster->impl_ = std::make_unique<Impl>();
  Impl& impl = *caster->impl_;

  // Triangles of zero area in float32 are left out: Open3D 0.16 aborts on them.
  impl.positions.reserve(mesh.vertices.size() * 3);
  for (const auto& v : mesh.vertices)
    for (int k = 0; k < 3; ++k) impl.positions.push_back(static_cast<float>(v[k]));
  for (size_t f = 0; f < mesh.faces.size(); ++f) {
    const auto& face = mesh.faces[f];
    const Eigen::Vector3f a = mesh.vertices[face[0]].cast<float>(), b = mesh.vertices[face[1]].cast<float>(),
                          c = mesh.vertices[face[2]].cast<float>();
    if ((b - a).cross(c - a).norm() <= 0) continue;
    for (int k = 0; k < 3; ++k) impl.indices.push_back(static_cast<uint32_t>(face[k]));
    caster->face_of_primitive_.push_back(static_cast<int>(f));
  }
  if (caster->face_of_primitive_.empty()) return InvalidInput("ray caster: every triangle of the mesh is degenerate");

  const size_t nv = mesh.vertices.size(), nf = caster->face_of_primitive_.size();
  impl.scene = embree::MakeTriangleScene(impl.positions.data(), nv, impl.indices.data(), nf);
  if (!impl.scene) return Failed("ray caster: Embree could not build a scene of " + std::to_string(nf) + " triangles");
  GetLogger("core")->debug("ray caster: {} triangles ({} degenerate left out)", nf, mesh.faces.size() - nf);
  return caster;
}

std::shared_ptr<const std::vector<Eigen::Vector3d>> RayCaster::PixelRaysFor(const CameraIntrinsics& k) const {
  std::lock_guard lock(rays_mutex_);
  const auto& c = rays_intrinsics_;
  if (!rays_ || c.width != k.width || c.height != k.height || c.fx != k.fx || c.fy != k.fy || c.cx != k.cx ||
      c.cy != k.cy || c.distortion != k.distortion) {
    rays_ = std::make_shared<const std::vector<Eigen::Vector3d>>(k.PixelRays());
    rays_intrinsics_ = k;
  }
  return rays_;
}

std::vector<float> RayCaster::CastRays(const std::vector<Eigen::Vector3d>& origins,
                                       const std::vector<Eigen::Vector3d>& directions, std::vector<int>* triangles,
                                       std::vector<Eigen::Vector2f>* barycentrics) const {
  M23_CHECK(origins.size() == directions.size());
  const int n = static_cast<int>(origins.size());
  std::vector<float> t(n);
  if (triangles) triangles->assign(n, -1);
  if (barycentrics) barycentrics->assign(n, Eigen::Vector2f::Zero());
  cv::parallel_for_(cv::Range(0, n), [&](const cv::Range& range) {
    for (int i = range.start; i < range.end; ++i) {
      const embree::Hit hit =
          embree::Intersect(impl_->scene.get(), origins[i].cast<float>(), directions[i].cast<float>());
      t[i] = hit.t;
      if (triangles && std::isfinite(hit.t)) (*triangles)[i] = face_of_primitive_[hit.primitive];
      if (barycentrics && std::isfinite(hit.t)) (*barycentrics)[i] = {hit.u, hit.v};
    }
  });
  return t;
}

bool RayCaster::CameraInRange(const Rigid3d& cam_from_world) const {
  // Beyond this the single-precision rays lose the object (and non-finite ones crash Embree):
  // from so far away it covers no pixel, which is what the render then says.
  const Eigen::Vector3d center = cam_from_world.Inverse().translation;
  return center.allFinite() && cam_from_world.rotation.coeffs().allFinite() &&
         (center - bounding_sphere_.center).norm() <= kMaxMeshScale * std::max(bounding_sphere_.radius, 1e-300);
}

RenderedView RayCaster::Render(const CameraIntrinsics& intrinsics, const Rigid3d& cam_from_world, bool shading) const {
  const auto pixel_rays = PixelRaysFor(intrinsics);
  const int width = intrinsics.width, height = intrinsics.height;
  const Rigid3d world_from_cam = cam_from_world.Inverse();
  const Eigen::Matrix3f world_from_cam_rotation = world_from_cam.RotationMatrix().cast<float>();
  const Eigen::Vector3f center = world_from_cam.translation.cast<float>();
  const Eigen::Matrix3d cam_from_world_rotation = cam_from_world.RotationMatrix();

  RenderedView view;
  view.depth = cv::Mat(height, width, CV_32F, cv::Scalar(std::numeric_limits<float>::quiet_NaN()));
  if (!shading) {
    view.triangle_id = cv::Mat(height, width, CV_32S, cv::Scalar(-1));
    view.mask = cv::Mat(height, width, CV_8U, cv::Scalar(0));
    const PixelSpans spans = ImageSpans(intrinsics, cam_from_world);
    const int row_begin = std::max(spans.y0, 0);
    const int row_end = std::min(spans.y0 + static_cast<int>(spans.rows.size()), height);
    if (row_begin >= row_end) return view;
    cv::parallel_for_(cv::Range(row_begin, row_end), [&](const cv::Range& rows) {
      Eigen::Vector3f directions[embree::kPacketRays];
      embree::Hit hits[embree::kPacketRays];
      for (int y = rows.start; y < rows.end; ++y) {
        const cv::Range span = spans.rows[y - spans.y0];
        const int begin = std::max(span.start, 0), end = std::min(span.end, width);
        for (int x0 = begin; x0 < end; x0 += embree::kPacketRays) {
          const int count = std::min(embree::kPacketRays, end - x0);
          for (int i = 0; i < count; ++i)
            directions[i] =
                world_from_cam_rotation * (*pixel_rays)[static_cast<size_t>(y) * width + x0 + i].cast<float>();
          embree::IntersectRays(impl_->scene.get(), center, directions, count, hits, true);
          for (int i = 0; i < count; ++i) {
            if (!std::isfinite(hits[i].t)) continue;
            view.depth.at<float>(y, x0 + i) = hits[i].t;
            view.triangle_id.at<int>(y, x0 + i) = face_of_primitive_[hits[i].primitive];
            view.mask.at<uint8_t>(y, x0 + i) = 255;
          }
        }
      }
    });
    return view;
  }
  view.normals = cv::Mat(height, width, CV_32FC3, cv::Scalar::all(0));
  view.geometric_normals = cv::Mat(height, width, CV_32FC3, cv::Scalar::all(0));
  view.triangle_id = cv::Mat(height, width, CV_32S, cv::Scalar(-1));
  view.barycentric = cv::Mat(height, width, CV_32FC2, cv::Scalar::all(0));
  view.mask = cv::Mat(height, width, CV_8U, cv::Scalar(0));
  if (!CameraInRange(cam_from_world)) return view;
  cv::parallel_for_(cv::Range(0, height), [&](const cv::Range& rows) {
    for (int y = rows.start; y < rows.end; ++y) {
      for (int x = 0; x < width; ++x) {
        // Directions keep z = 1 in the camera frame, so the hit distance t is the depth z.
        const Eigen::Vector3f direction =
            world_from_cam_rotation * (*pixel_rays)[static_cast<size_t>(y) * width + x].cast<float>();
        const embree::Hit hit = embree::Intersect(impl_->scene.get(), center, direction);
        if (!std::isfinite(hit.t)) continue;
        const int face_index = face_of_primitive_[hit.primitive];
        const Eigen::Vector3d n_cam =
            cam_from_world_rotation * SurfaceNormalAt(mesh_, face_index, Eigen::Vector2d(hit.u, hit.v));
        const Eigen::Vector3d g_cam = cam_from_world_rotation * face_normals_[face_index];
        view.depth.at<float>(y, x) = hit.t;
        view.normals.at<cv::Vec3f>(y, x) = cv::Vec3f(n_cam.x(), n_cam.y(), n_cam.z());
        view.geometric_normals.at<cv::Vec3f>(y, x) = cv::Vec3f(g_cam.x(), g_cam.y(), g_cam.z());
        view.triangle_id.at<int>(y, x) = face_index;
        view.barycentric.at<cv::Vec2f>(y, x) = cv::Vec2f(hit.u, hit.v);
        view.mask.at<uint8_t>(y, x) = 255;
      }
    }
  });
  return view;
}

double RayCaster::mean_edge_length() const {
  std::call_once(edge_once_, [this] { mean_edge_length_ = MeanEdgeLength(mesh_); });
  return mean_edge_length_;
}

const std::vector<Eigen::Vector3d>& RayCaster::hull_vertices() const {
  std::call_once(hull_once_, [this] { hull_vertices_ = HullVertices(mesh_.vertices); });
  return hull_vertices_;
}

const RayCaster::LeanShading& RayCaster::lean_shading() const {
  std::call_once(lean_once_, [this] {
    const size_t n = face_of_primitive_.size();
    lean_shading_.corner_normals.resize(n);
    lean_shading_.face_normals.resize(n);
    for (size_t p = 0; p < n; ++p) {
      const int f = face_of_primitive_[p];
      for (int k = 0; k < 3; ++k)
        lean_shading_.corner_normals[p].col(k) = mesh_.normals[mesh_.faces[f][k]].cast<float>();
      lean_shading_.face_normals[p] = face_normals_[f].cast<float>();
    }
  });
  return lean_shading_;
}

int64_t RayCaster::RenderNormals(const CameraIntrinsics& intrinsics, const Rigid3d& cam_from_world,
                                 const PixelSpans& spans, bool face_normals, cv::Mat* normals, cv::Mat* mask, int step,
                                 bool packets, const std::vector<Eigen::Vector3f>* shown_face_normals) const {
  step = std::max(step, 1);
  M23_CHECK(shown_face_normals == nullptr || (face_normals && shown_face_normals->size() == mesh_.faces.size()));
  const auto pixel_rays = PixelRaysFor(intrinsics);
  const int width = intrinsics.width, height = intrinsics.height;
  if (normals->rows != height || normals->cols != width || normals->type() != CV_32FC3)
    normals->create(height, width, CV_32FC3);
  if (mask->rows != height || mask->cols != width || mask->type() != CV_8U) mask->create(height, width, CV_8U);
  mask->setTo(0);
  const int row_begin = std::max(spans.y0, 0);
  const int row_end = std::min(spans.y0 + static_cast<int>(spans.rows.size()), height);
  if (row_begin >= row_end || !CameraInRange(cam_from_world)) return 0;
  const LeanShading& shading = lean_shading();
  const Rigid3d world_from_cam = cam_from_world.Inverse();
  const Eigen::Matrix3f world_from_cam_rotation = world_from_cam.RotationMatrix().cast<float>();
  const Eigen::Vector3f center = world_from_cam.translation.cast<float>();
  const Eigen::Matrix3f cam_from_world_rotation = cam_from_world.RotationMatrix().cast<float>();
  std::atomic<int64_t> rays{0};
  cv::parallel_for_(cv::Range(row_begin, row_end), [&](const cv::Range& rows) {
    int64_t cast = 0;
    Eigen::Vector3f directions[embree::kPacketRays];
    embree::Hit hits[embree::kPacketRays];
    int xs[embree::kPacketRays];
    for (int y = rows.start; y < rows.end; ++y) {
      cv::Vec3f* n_row = normals->ptr<cv::Vec3f>(y);
      uint8_t* m_row = mask->ptr<uint8_t>(y);
      auto shade = [&](int x, const embree::Hit& hit) {
        if (!std::isfinite(hit.t)) return;
        Eigen::Vector3f n = shown_face_normals != nullptr ? (*shown_face_normals)[face_of_primitive_[hit.primitive]]
                                                          : shading.face_normals[hit.primitive];
        if (!face_normals) {
          // SurfaceNormalAt in single precision: the corners' normals interpolated, renormalised.
          const Eigen::Vector3f interpolated =
              shading.corner_normals[hit.primitive] * Eigen::Vector3f(1 - hit.u - hit.v, hit.u, hit.v);
          const float norm = interpolated.norm();
          if (norm > 0) n = interpolated / norm;
        }
        n = cam_from_world_rotation * n;
        n_row[x] = cv::Vec3f(n.x(), n.y(), n.z());
        m_row[x] = 255;
      };
      const cv::Range span = spans.rows[y - spans.y0];
      const int begin = std::max(span.start, 0), end = std::min(span.end, width);
      const int first = SubsampleStart(begin, y, step);
      if (first < end) cast += (end - 1 - first) / step + 1;
      for (int x0 = first; x0 < end; x0 += step * embree::kPacketRays) {
        int count = 0;
        for (int x = x0; x < end && count < embree::kPacketRays; x += step) {
          xs[count] = x;
          directions[count++] =
              world_from_cam_rotation * (*pixel_rays)[static_cast<size_t>(y) * width + x].cast<float>();
        }
        embree::IntersectRays(impl_->scene.get(), center, directions, count, hits, packets);
        for (int i = 0; i < count; ++i) shade(xs[i], hits[i]);
      }
    }
    rays += cast;
  });
  return rays.load();
}

PixelSpans RayCaster::ImageSpans(const CameraIntrinsics& intrinsics, const Rigid3d& cam_from_world) const {
  const int width = intrinsics.width, height = intrinsics.height;
  const PixelSpans all(cv::Rect(0, 0, width, height));
  if (!CameraInRange(cam_from_world)) return PixelSpans();
  if (intrinsics.HasDistortion()) return all;
  const std::vector<Eigen::Vector3d>& hull = hull_vertices();
  std::vector<cv::Point2f> projected;
  projected.reserve(hull.size());
  for (const Eigen::Vector3d& v : hull) {
    const Eigen::Vector3d p = cam_from_world * v;
    if (!(p.z() > 1e-9 * std::max(1.0, bounding_sphere_.radius))) return all;
    const double u = intrinsics.fx * p.x() / p.z() + intrinsics.cx, w = intrinsics.fy * p.y() / p.z() + intrinsics.cy;
    // A vertex nearly in the camera's plane projects so far out that single precision would move
    // the polygon's edges by more than the margin: cast everything instead.
    if (!(std::abs(u) < 1e5 && std::abs(w) < 1e5)) return all;
    projected.emplace_back(static_cast<float>(u), static_cast<float>(w));
  }
  std::vector<cv::Point2f> polygon;
  cv::convexHull(projected, polygon);
  float v_lo = std::numeric_limits<float>::infinity(), v_hi = -v_lo;
  for (const cv::Point2f& p : polygon) {
    v_lo = std::min(v_lo, p.y);
    v_hi = std::max(v_hi, p.y);
  }
  // Rows whose band [y - 1, y + 1] meets the polygon, clipped to the image.
  const int y0 = std::max(0, static_cast<int>(std::ceil(v_lo - 1))),
            y1 = std::min(height - 1, static_cast<int>(std::floor(v_hi + 1)));
  if (y0 > y1) return PixelSpans();
  // The polygon's extent along each line v = k for k in [y0 - 1, y1 + 1], from its edges'
  // crossings, then over each row's band from the lines at its ends and the vertices inside it
  // (a convex polygon is widest over a band at one of those).
  const int lines = y1 - y0 + 3;
  std::vector<float> lo(lines, std::numeric_limits<float>::infinity()),
      hi(lines, -std::numeric_limits<float>::infinity());
  auto extend = [&](int line, float u) {
    if (line < 0 || line >= lines) return;
    lo[line] = std::min(lo[line], u);
    hi[line] = std::max(hi[line], u);
  };
  for (size_t i = 0; i < polygon.size(); ++i) {
    const cv::Point2f a = polygon[i], b = polygon[(i + 1) % polygon.size()];
    if (a.y == b.y) continue;
    const int k0 = std::max(y0 - 1, static_cast<int>(std::ceil(std::min(a.y, b.y))));
    const int k1 = std::min(y1 + 1, static_cast<int>(std::floor(std::max(a.y, b.y))));
    for (int k = k0; k <= k1; ++k)
      extend(k - (y0 - 1), a.x + (static_cast<float>(k) - a.y) / (b.y - a.y) * (b.x - a.x));
  }
  std::vector<float> band_lo(y1 - y0 + 1), band_hi(y1 - y0 + 1);
  for (int y = y0; y <= y1; ++y) {
    band_lo[y - y0] = std::min(lo[y - y0], lo[y - y0 + 2]);
    band_hi[y - y0] = std::max(hi[y - y0], hi[y - y0 + 2]);
  }
  for (const cv::Point2f& p : polygon) {
    for (int y = std::max(y0, static_cast<int>(std::ceil(p.y - 1)));
         y <= std::min(y1, static_cast<int>(std::floor(p.y + 1))); ++y) {
      band_lo[y - y0] = std::min(band_lo[y - y0], p.x);
      band_hi[y - y0] = std::max(band_hi[y - y0], p.x);
    }
  }
  PixelSpans spans;
  spans.y0 = y0;
  spans.rows.resize(y1 - y0 + 1, cv::Range(0, 0));
  for (int i = 0; i <= y1 - y0; ++i) {
    if (!(band_lo[i] <= band_hi[i])) continue;
    const double begin = std::max(0.0, std::floor(static_cast<double>(band_lo[i])) - 1),
                 end = std::min<double>(width, std::ceil(static_cast<double>(band_hi[i])) + 2);
    if (begin < end) spans.rows[i] = cv::Range(static_cast<int>(begin), static_cast<int>(end));
  }
  return spans;
}

std::vector<ClosestPoint> RayCaster::ClosestPoints(const std::vector<Eigen::Vector3d>& queries) const {
  std::call_once(closest_once_, [this] {
    InitOpen3dLogging();
    const int64_t nv = static_cast<int64_t>(mesh_.vertices.size());
    const int64_t nf = static_cast<int64_t>(face_of_primitive_.size());
    impl_->closest = std::make_unique<open3d::t::geometry::RaycastingScene>();
    impl_->closest->AddTriangles(o3c::Tensor(impl_->positions, {nv, 3}, o3c::Float32),
                                 o3c::Tensor(impl_->indices, {nf, 3}, o3c::UInt32));
  });
  const int64_t n = static_cast<int64_t>(queries.size());
  std::vector<ClosestPoint> out(n);
  if (n == 0) return out;
  std::vector<float> q(static_cast<size_t>(n) * 3);
  for (int64_t i = 0; i < n; ++i)
    for (int k = 0; k < 3; ++k) q[i * 3 + k] = static_cast<float>(queries[i][k]);
  auto result = impl_->closest->ComputeClosestPoints(o3c::Tensor(q, {n, 3}, o3c::Float32));
  const float* points = result["points"].GetDataPtr<float>();
  const uint32_t* ids = result["primitive_ids"].GetDataPtr<uint32_t>();
  for (int64_t i = 0; i < n; ++i) {
    ClosestPoint& c = out[i];
    c.triangle = face_of_primitive_[ids[i]];
    // Re-express the point on its face in double: float32 positions would limit the accuracy of
    // small distances. Barycentrics of the float point, clamped to the face, then the point again.
    const auto& face = mesh_.faces[c.triangle];
    const Eigen::Vector3d a = mesh_.vertices[face[0]], b = mesh_.vertices[face[1]], cc = mesh_.vertices[face[2]];
    const Eigen::Vector3d p(points[i * 3], points[i * 3 + 1], points[i * 3 + 2]);
    const Eigen::Vector3d e1 = b - a, e2 = cc - a, w = p - a;
    const double d11 = e1.dot(e1), d12 = e1.dot(e2), d22 = e2.dot(e2), w1 = w.dot(e1), w2 = w.dot(e2);
    const double det = d11 * d22 - d12 * d12;
    double u = det > 0 ? (d22 * w1 - d12 * w2) / det : 0, v = det > 0 ? (d11 * w2 - d12 * w1) / det : 0;
    u = std::clamp(u, 0.0, 1.0);
    v = std::clamp(v, 0.0, 1.0 - u);
    c.barycentric = {u, v};
    c.point = a + u * e1 + v * e2;
  }
  return out;
}

}  // namespace m23
