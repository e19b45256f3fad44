#include "core/raycaster.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "core/shapes.h"

namespace m23 {
namespace {

// A unit sphere at the origin seen from (0, 0, 4): rendered normals against the analytic ones,
// depth against the ray-sphere intersection.
TEST(RayCaster, SphereNormalsAndDepthMatchAnalytic) {
  const Mesh sphere = MakeSphere(6);  // 82k faces: chord error ~ 1.3e-4 of the radius
  auto caster = RayCaster::Create(sphere);
  ASSERT_TRUE(caster.ok()) << caster.status().ToString();
  const CameraIntrinsics k = CameraIntrinsics::FromFieldOfView(256, 192, 40);
  const Eigen::Vector3d eye(0, 0, 4);
  const Rigid3d cam_from_world = LookAt(eye, Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitY());
  const RenderedView view = (*caster)->Render(k, cam_from_world);

  const Rigid3d world_from_cam = cam_from_world.Inverse();
  int hits = 0, expected_hits = 0;
  double max_normal_deg = 0, max_depth_error = 0;
  for (int y = 0; y < k.height; ++y) {
    for (int x = 0; x < k.width; ++x) {
      const Eigen::Vector3d ray_cam = k.Unproject({x, y});
      const Eigen::Vector3d d = world_from_cam.rotation * ray_cam;  // not unit: z_cam = 1
      // |eye + t d|^2 = 1
      const double a = d.squaredNorm(), b = 2 * eye.dot(d), c = eye.squaredNorm() - 1;
      const double disc = b * b - 4 * a * c;
      const bool analytic_hit = disc > 0;
      const bool hit = view.mask.at<uint8_t>(y, x) != 0;
      expected_hits += analytic_hit;
      hits += hit;
      // Pixels near the silhouette may differ between the sphere and its polyhedron.
      if (!analytic_hit || !hit || disc < 0.05 * b * b) continue;
      const double t = (-b - std::sqrt(disc)) / (2 * a);
      max_depth_error = std::max(max_depth_error, std::abs(view.depth.at<float>(y, x) - t));
      const Eigen::Vector3d n_true = cam_from_world.rotation * (eye + t * d).normalized();
      const cv::Vec3f n = view.normals.at<cv::Vec3f>(y, x);
      max_normal_deg = std::max(max_normal_deg, AngleBetweenDeg(n_true, Eigen::Vector3d(n[0], n[1], n[2])));
      ASSERT_LT(n[2], 0) << "visible normals face the camera";
    }
  }
  EXPECT_NEAR(hits, expected_hits, 0.01 * expected_hits);
  EXPECT_LT(max_depth_error, 2e-4);  // radius 1: the polyhedron lies within 1.3e-4 inside
  EXPECT_LT(max_normal_deg, 0.05);   // interpolated normals of an 82k-face sphere
}

// The lean render: inside its image spans the same mask and normals as Render, and Render finds
// no hit outside them; a subsample casts exactly its pixels. Render without shading gives the
// same depths and faces.
TEST(RayCaster, LeanRenderMatchesRenderAndSpansHoldEveryHit) {
  const Mesh sphere = MakeSphere(4);
  auto caster = RayCaster::Create(sphere);
  ASSERT_TRUE(caster.ok());
  const CameraIntrinsics k = CameraIntrinsics::FromFieldOfView(200, 150, 40);
  // Off-centre, near (the sphere large in the image) and far (small).
  for (const Eigen::Vector3d& eye : {Eigen::Vector3d(0.7, -0.4, 3.0), Eigen::Vector3d(2.0, 1.0, 9.0)}) {
    const Rigid3d pose = LookAt(eye, Eigen::Vector3d(0.3, 0.2, 0), Eigen::Vector3d::UnitY());
    const RenderedView full = (*caster)->Render(k, pose);
    const PixelSpans spans = (*caster)->ImageSpans(k, pose);
    int64_t in_spans = 0, in_spans_sub = 0;
    for (int y = 0; y < k.height; ++y)
      for (int x = 0; x < k.width; ++x) {
        in_spans += spans.Contains(x, y);
        in_spans_sub += spans.Contains(x, y) && (x + y) % 3 == 0;
      }
    EXPECT_LT(in_spans, k.width * k.height);
    EXPECT_EQ(spans.Count(), in_spans);
    EXPECT_EQ(spans.Count(3), in_spans_sub);
    // Render without shading (packets over the spans): the same mask, faces and depths.
    const RenderedView unshaded = (*caster)->Render(k, pose, /*shading=*/false);
    EXPECT_TRUE(unshaded.normals.empty() && unshaded.geometric_normals.empty() && unshaded.barycentric.empty());
    EXPECT_EQ(cv::countNonZero(unshaded.mask != full.mask), 0);
    EXPECT_EQ(cv::countNonZero(unshaded.triangle_id != full.triangle_id), 0);
    EXPECT_LT(cv::norm(unshaded.depth, full.depth, cv::NORM_INF, full.mask), 1e-5);
    EXPECT_EQ(cv::countNonZero(unshaded.depth == unshaded.depth), cv::countNonZero(full.mask));  // NaN elsewhere
    for (bool face : {false, true}) {
      // One ray at a time, and in packets of 8 (the default): the same rays, the same hits (up to
      // rounding on shared edges, which this sphere's pixels do not meet).
      cv::Mat one_normals, one_mask;
      const int64_t one_rays = (*caster)->RenderNormals(k, pose, spans, face, &one_normals, &one_mask, 1, false);
      EXPECT_EQ(one_rays, in_spans);
      EXPECT_EQ(cv::countNonZero(one_mask != full.mask), 0);
      cv::Mat normals, mask;
      const int64_t rays = (*caster)->RenderNormals(k, pose, spans, face, &normals, &mask);
      EXPECT_EQ(rays, in_spans);
      EXPECT_EQ(cv::countNonZero(mask != full.mask), 0);
      EXPECT_LT(cv::norm(normals, one_normals, cv::NORM_INF, mask), 1e-5);
      const cv::Mat& reference = face ? full.geometric_normals : full.normals;
      double worst = 0;
      for (int y = 0; y < k.height; ++y)
        for (int x = 0; x < k.width; ++x) {
          if (!full.mask.at<uint8_t>(y, x)) continue;
          EXPECT_TRUE(spans.Contains(x, y));
          worst = std::max(worst, cv::norm(normals.at<cv::Vec3f>(y, x) - reference.at<cv::Vec3f>(y, x)));
        }
      EXPECT_LT(worst, 1e-6);  // single-precision shading against Render's double
      cv::Mat sub_normals, sub_mask;
      const int64_t sub_rays = (*caster)->RenderNormals(k, pose, spans, face, &sub_normals, &sub_mask, 3);
      EXPECT_EQ(sub_rays, in_spans_sub);
      for (int y = 0; y < k.height; ++y)
        for (int x = 0; x < k.width; ++x)
          ASSERT_EQ(sub_mask.at<uint8_t>(y, x), (x + y) % 3 == 0 ? full.mask.at<uint8_t>(y, x) : 0) << x << "," << y;
    }
  }
}

// The spans of a non-convex mesh (its convex hull's projection) hold every pixel Render hits, from
// near and far, off-centre and with the mesh partly out of the image, with few pixels to spare;
// a flat mesh (no 3D hull: its bounding box's corners) too.
TEST(RayCaster, ImageSpansHoldEveryHitOfANonConvexOrFlatMesh) {
  Mesh flat;
  flat.vertices = {{-1, -1, 0}, {1, -1, 0}, {1, 1, 0}, {-1, 1, 0}};
  flat.faces = {{0, 1, 2}, {0, 2, 3}};
  const CameraIntrinsics k = CameraIntrinsics::FromFieldOfView(320, 240, 50);
  for (const Mesh& mesh : {MakeBumpy(4), flat}) {
    auto caster = RayCaster::Create(mesh);
    ASSERT_TRUE(caster.ok());
    const Sphere sphere = (*caster)->bounding_sphere();
    const size_t hull = (*caster)->hull_vertices().size();
    if (mesh.vertices.size() == 4) {
      EXPECT_EQ(hull, 8u);  // qhull refuses a flat set: the bounding box's corners
    } else {
      EXPECT_GT(hull, 20u);  // a real hull: its extreme vertices, a fraction of the bumpy mesh's
      EXPECT_LT(hull, mesh.vertices.size() / 2);
    }
    int64_t hits = 0, spans_pixels = 0, missed = 0;
    for (int i = 0; i < 12; ++i) {
      const double a = 2 * M_PI * i / 12, distance = (1.3 + 0.6 * (i % 4)) * sphere.radius / std::tan(25 * M_PI / 180);
      const Eigen::Vector3d eye = sphere.center + distance * Eigen::Vector3d(std::sin(a), 0.5 - 0.1 * i, std::cos(a));
      // Every third view looks past the mesh sideways and every fourth up, so that part of it
      // leaves the image at a side or at the top.
      const Eigen::Vector3d target = sphere.center + Eigen::Vector3d(i % 3 == 0 ? 0.9 * sphere.radius : 0.0,
                                                                     i % 4 == 1 ? 0.8 * sphere.radius : 0.0, 0.0);
      const Rigid3d pose = LookAt(eye, target, Eigen::Vector3d::UnitY());
      const RenderedView full = (*caster)->Render(k, pose);
      const PixelSpans spans = (*caster)->ImageSpans(k, pose);
      spans_pixels += spans.Count();
      for (int y = 0; y < k.height; ++y)
        for (int x = 0; x < k.width; ++x) {
          if (!full.mask.at<uint8_t>(y, x)) continue;
          ++hits;
          missed += !spans.Contains(x, y);
        }
    }
    std::printf("measured image spans: %lld hits, %lld pixels in the spans (%.2f of them), %lld hits outside\n",
                static_cast<long long>(hits), static_cast<long long>(spans_pixels),
                static_cast<double>(hits) / static_cast<double>(spans_pixels), static_cast<long long>(missed));
    ASSERT_GT(hits, 10000);
    EXPECT_EQ(missed, 0);
    // From inside the hull (at the centre of the bumpy mesh, or just above the flat one looking
    // along it) a hull vertex is behind the camera: every pixel.
    const Rigid3d inside = LookAt(sphere.center + Eigen::Vector3d(0, 0, 1e-3 * sphere.radius),
                                  sphere.center + Eigen::Vector3d(1, 0, 0), Eigen::Vector3d::UnitZ());
    EXPECT_EQ((*caster)->ImageSpans(k, inside).Count(), static_cast<int64_t>(k.width) * k.height);
    // Nearly every pixel cast is a hit (measured 0.94 and 0.93; the bounding sphere's box gave
    // about a fifth on the coarse armadillo in `bench align`).
    EXPECT_GT(static_cast<double>(hits), 0.85 * static_cast<double>(spans_pixels));
  }
}

// Packets of 8 against one ray at a time on a bumpy mesh of 82k small faces, where many rays
// graze edges: Embree's packet and single-ray kernels may round differently there, so the hits
// are compared, not assumed equal.
TEST(RayCaster, PacketsGiveTheHitsOfOneRayAtATime) {
  const Mesh bumpy = MakeBumpy(6);
  auto caster = RayCaster::Create(bumpy);
  ASSERT_TRUE(caster.ok());
  // A width that is no multiple of 8, an odd box and every other pixel: packets left part-full.
  const CameraIntrinsics k = CameraIntrinsics::FromFieldOfView(637, 480, 40);
  const Sphere sphere = (*caster)->bounding_sphere();
  int64_t hits = 0, mask_differs = 0;
  double worst_deg = 0;
  for (int i = 0; i < 4; ++i) {
    const double a = 2 * M_PI * i / 4 + 0.3;
    const Rigid3d pose =
        LookAt(sphere.center + 3.2 * sphere.radius * Eigen::Vector3d(std::sin(a), 0.4, std::cos(a)).normalized(),
               sphere.center, Eigen::Vector3d::UnitY());
    const cv::Rect box = i % 2 ? cv::Rect(0, 0, k.width, k.height) : cv::Rect(3, 5, 621, 467);
    const int step = i < 2 ? 1 : 2;
    cv::Mat one_normals, one_mask, normals, mask;
    const int64_t one_rays = (*caster)->RenderNormals(k, pose, box, false, &one_normals, &one_mask, step, false);
    const int64_t rays = (*caster)->RenderNormals(k, pose, box, false, &normals, &mask, step, true);
    int64_t pixels = 0;
    for (int y = box.y; y < box.y + box.height; ++y)
      for (int x = box.x; x < box.x + box.width; ++x) pixels += (x + y) % step == 0;
    EXPECT_EQ(one_rays, pixels);
    EXPECT_EQ(rays, pixels);
    hits += cv::countNonZero(one_mask);
    mask_differs += cv::countNonZero(one_mask != mask);
    for (int y = 0; y < k.height; ++y)
      for (int x = 0; x < k.width; ++x) {
        if (!one_mask.at<uint8_t>(y, x) || !mask.at<uint8_t>(y, x)) continue;
        const cv::Vec3f p = normals.at<cv::Vec3f>(y, x), q = one_normals.at<cv::Vec3f>(y, x);
        worst_deg = std::max(worst_deg, std::acos(std::clamp(static_cast<double>(p.dot(q)), -1.0, 1.0)) * 180 / M_PI);
      }
  }
  std::printf("measured packets vs one ray: %lld of %lld hits differ in the mask; worst normal %.2g deg\n",
              static_cast<long long>(mask_differs), static_cast<long long>(hits), worst_deg);
  ASSERT_GT(hits, 50000);
  EXPECT_LE(mask_differs, hits / 10000);  // at most 1 in 10,000 (silhouette grazes); measured 0
  // A ray on a shared edge may report the neighbouring face, whose interpolated normal differs by
  // about the faces' angle over a distance of rounding, and the angle of two single-precision unit
  // vectors is itself rounded to about 0.02 degree: measured 0.048 degree at most.
  EXPECT_LT(worst_deg, 0.1);
}

TEST(RayCaster, IdsAndBarycentricsReconstructTheHitPoint) {
  const Mesh cube = MakeCube(4);
  auto caster = RayCaster::Create(cube);
  ASSERT_TRUE(caster.ok());
  const CameraIntrinsics k = CameraIntrinsics::FromFieldOfView(64, 64, 60);
  const Rigid3d cam_from_world = LookAt({2.5, 1.5, 3}, Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitY());
  const RenderedView view = (*caster)->Render(k, cam_from_world);
  const Rigid3d world_from_cam = cam_from_world.Inverse();
  int checked = 0;
  for (int y = 0; y < k.height; ++y) {
    for (int x = 0; x < k.width; ++x) {
      const int f = view.triangle_id.at<int>(y, x);
      if (f < 0) continue;
      const cv::Vec2f b = view.barycentric.at<cv::Vec2f>(y, x);
      const auto& face = cube.faces[f];
      const Eigen::Vector3d from_ids =
          (1 - b[0] - b[1]) * cube.vertices[face[0]] + b[0] * cube.vertices[face[1]] + b[1] * cube.vertices[face[2]];
      const Eigen::Vector3d from_depth = world_from_cam * (k.Unproject({x, y}) * view.depth.at<float>(y, x));
      ASSERT_LT((from_ids - from_depth).norm(), 1e-5);
      const cv::Vec3f g = view.geometric_normals.at<cv::Vec3f>(y, x);
      ASSERT_NEAR(std::abs(g[0]) + std::abs(g[1]) + std::abs(g[2]), cv::norm(g) < 1.01 ? 1.0 : 0, 0.8);
      ++checked;
    }
  }
  EXPECT_GT(checked, 1000);
}

TEST(RayCaster, ClosestPointsOnACube) {
  auto caster = RayCaster::Create(MakeCube(2));
  ASSERT_TRUE(caster.ok());
  const auto closest = (*caster)->ClosestPoints({{3, 0.25, 0.5}, {0.2, 0.1, 0.9}, {2, 2, 2}});
  EXPECT_LT((closest[0].point - Eigen::Vector3d(1, 0.25, 0.5)).norm(), 1e-6);
  EXPECT_LT((closest[1].point - Eigen::Vector3d(0.2, 0.1, 1)).norm(), 1e-6);  // from inside
  EXPECT_LT((closest[2].point - Eigen::Vector3d(1, 1, 1)).norm(), 1e-6);      // a corner
}

TEST(RayCaster, DegenerateTrianglesAreLeftOutNotFatal) {
  Mesh mesh = MakeCube(1);
  mesh.faces.push_back({0, 0, 1});
  mesh.vertices.push_back(mesh.vertices[0]);
  mesh.faces.push_back({0, static_cast<int>(mesh.vertices.size()) - 1, 1});  // zero area, distinct ids
  auto caster = RayCaster::Create(mesh);
  ASSERT_TRUE(caster.ok());
  const auto t = (*caster)->CastRays({{0, 0, 5}}, {{0, 0, -1}});
  EXPECT_NEAR(t[0], 4.0, 1e-6);
  EXPECT_EQ((*caster)->ClosestPoints({{0, 0, 3}})[0].point.z(), 1.0);
}

TEST(RayCaster, FarOrNonFiniteCamerasAndRaysSeeNothing) {
  auto caster = RayCaster::Create(MakeCube(1));
  ASSERT_TRUE(caster.ok());
  CameraIntrinsics k;
  k.width = 32;
  k.height = 24;
  k.fx = k.fy = 40;
  k.cx = 16;
  k.cy = 12;
  const Rigid3d near(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, 5));
  EXPECT_TRUE((*caster)->CameraInRange(near));
  EXPECT_GT(cv::countNonZero((*caster)->Render(k, near).mask), 100);
  for (double far : {1e308, 1e20, std::numeric_limits<double>::infinity()}) {
    const Rigid3d pose(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, far));
    EXPECT_FALSE((*caster)->CameraInRange(pose)) << far;
    EXPECT_EQ(cv::countNonZero((*caster)->Render(k, pose).mask), 0) << far;
  }
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const auto t = (*caster)->CastRays({{0, 0, nan}, {0, 0, 1e300}, {0, 0, 5}}, {{0, 0, -1}, {0, 0, -1}, {0, 0, -1}});
  EXPECT_FALSE(std::isfinite(t[0]));
  EXPECT_FALSE(std::isfinite(t[1]));  // 1e300 is infinite as a float
  EXPECT_NEAR(t[2], 4.0, 1e-6);
}

TEST(RayCaster, RefusesAMeshWithAStrayVertexFarAway) {
  Mesh mesh = MakeCube(1);
  mesh.vertices[3] = Eigen::Vector3d(0, 0, 1e15);
  const auto caster = RayCaster::Create(mesh);
  ASSERT_FALSE(caster.ok());
  EXPECT_NE(caster.status().message().find("vertex 3 at"), std::string::npos) << caster.status().message();
}

}  // namespace
}  // namespace m23
