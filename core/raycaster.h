// Ray casting against one mesh: rendered depth, normals, triangle ids and barycentrics from a
// camera, and closest-point queries.
//
// The acceleration structure for rays (Embree's BVH, used directly) is built once in Create() and
// reused for every pose, because alignment re-renders the same mesh hundreds of times. Closest
// points go through Open3D's RaycastingScene (Embree's point queries), built on first use.
// Debian's Open3D 0.16 answers every CastRays with no hit, which is why rays do not go through
// it. Degenerate triangles are left out of both (Open3D 0.16 aborts on them); triangle ids
// still refer to the faces of the mesh given to Create().
#pragma once

#include <Eigen/Core>
#include <memory>
#include <mutex>
#include <opencv2/core.hpp>
#include <vector>

#include "core/camera.h"
#include "core/geometry.h"
#include "core/mesh.h"
#include "core/status.h"

namespace m23 {

/// What a render produces, per pixel.
struct RenderedView {
  cv::Mat depth;              ///< CV_32F: z of the hit in the camera frame; NaN where no hit.
  cv::Mat normals;            ///< CV_32FC3: interpolated vertex normal, camera frame, unit.
  cv::Mat geometric_normals;  ///< CV_32FC3: the hit face's normal, camera frame.
  cv::Mat triangle_id;        ///< CV_32S: index of the hit face, -1 where no hit.
  cv::Mat barycentric;        ///< CV_32FC2: weights of the face's 2nd and 3rd vertices.
  cv::Mat mask;               ///< CV_8U: 255 where a ray hit the mesh.
};

/// The subsample of 1/step of the pixels that the lean render and the alignment score: those with
/// (x + y) % step == 0. Returns its first column x >= begin in row y (any sign).
inline int SubsampleStart(int begin, int y, int step) {
  return begin + ((-(begin + y)) % step + step) % step;
}

/// Pixels to cast, row by row: row `y0 + i` from `rows[i].start` to `rows[i].end` (exclusive; no
/// pixel when start >= end). Rows outside [y0, y0 + rows.size()) hold none.
struct PixelSpans {
  int y0 = 0;
  std::vector<cv::Range> rows;

  PixelSpans() = default;
  /// Every pixel of `box` (implicit: a rectangle is a set of spans).
  PixelSpans(const cv::Rect& box);  // NOLINT(google-explicit-constructor)
  bool Contains(int x, int y) const;
  /// The pixels with (x + y) % step == 0 (every pixel for step 1), of the spans as they are (a
  /// render clips them to its image first).
  int64_t Count(int step = 1) const;
};

/// The closest point of the mesh to a query point.
struct ClosestPoint {
  Eigen::Vector3d point;
  int triangle = -1;
  Eigen::Vector2d barycentric;  ///< Weights of the face's 2nd and 3rd vertices.
};

class RayCaster {
 public:
  /// Builds the acceleration structure. The mesh is copied; vertex normals are computed when it
  /// has none. Fails on an empty or invalid mesh.
  static StatusOr<std::unique_ptr<RayCaster>> Create(const Mesh& mesh);
  ~RayCaster();

  const Mesh& mesh() const { return mesh_; }
  /// The mesh's bounding sphere (BoundingSphere of its vertices), computed once.
  const Sphere& bounding_sphere() const { return bounding_sphere_; }
  /// FaceNormals of the mesh (zero for a face of zero area), computed once: the blend and the
  /// snapping read them for every view.
  const std::vector<Eigen::Vector3d>& face_normals() const { return face_normals_; }
  /// MeanEdgeLength of the mesh, computed on first use (a third of a second at a million
  /// vertices, and the blend and the snapping ask for it once per view).
  double mean_edge_length() const;

  /// Whether a camera at `cam_from_world` is finite and within kMaxMeshScale bounding radii of
  /// the mesh; the renders below show nothing (an empty mask) from a camera that is not.
  bool CameraInRange(const Rigid3d& cam_from_world) const;

  /// Renders the mesh seen by `intrinsics` at `cam_from_world`. Thread-safe. With `shading`
  /// false only `depth`, `triangle_id` and `mask` are made (the others stay empty), cast in
  /// packets over ImageSpans' pixels only: what the blend and the snapping read, at about half
  /// the time and a third of the memory.
  RenderedView Render(const CameraIntrinsics& intrinsics, const Rigid3d& cam_from_world, bool shading = true) const;

  /// The lean render of the alignment's many evaluations: only the normals (camera frame; each
  /// face's own with `face_normals`, else interpolated) and the mask, cast only at the pixels of
  /// `spans` (clipped to the image; elsewhere the mask is 0 and the normals are not written).
  /// `normals` (CV_32FC3) and `mask` (CV_8U) are reallocated only when their size differs, so
  /// buffers are reused between calls. `step` > 1 casts only the pixels with (x + y) % step == 0
  /// (a subsample of 1/step of them, spread evenly). Thread-safe for distinct buffers.
  /// `packets` casts each row's rays 8 at a time (embree::IntersectPacket), else one at a time
  /// (the same hits up to rounding on shared edges, where a ray may report the other face).
  /// Normals are interpolated in single precision (the outputs' own). `shown_face_normals`
  /// (optional, with `face_normals`; one world-frame normal per mesh face) replaces each face's own
  /// normal with the given one. Returns the rays cast.
  int64_t RenderNormals(const CameraIntrinsics& intrinsics, const Rigid3d& cam_from_world, const PixelSpans& spans,
                        bool face_normals, cv::Mat* normals, cv::Mat* mask, int step = 1, bool packets = true,
                        const std::vector<Eigen::Vector3f>* shown_face_normals = nullptr) const;

  /// Every pixel where the mesh can appear at `cam_from_world`: per row, the span of the
  /// projection of the mesh's convex hull over that row and its two neighbours, plus one pixel
  /// each side, clipped to the image. The whole image when a hull vertex is not in front of the
  /// camera (as when the camera is inside the hull) or projects beyond 1e5 pixels, or the camera
  /// has distortion; no pixel when the camera is out of range.
  PixelSpans ImageSpans(const CameraIntrinsics& intrinsics, const Rigid3d& cam_from_world) const;

  /// The vertices of the mesh's convex hull (qhull through Open3D; the 8 corners of the mesh's
  /// bounding box when the hull is degenerate, as for a flat mesh), computed on first use.
  const std::vector<Eigen::Vector3d>& hull_vertices() const;

  /// Closest surface points, one per query (parallel).
  std::vector<ClosestPoint> ClosestPoints(const std::vector<Eigen::Vector3d>& queries) const;

  /// Distance along each ray (origin, direction) to the first hit, in units of the direction's
  /// length; infinity where there is none. `triangles` (optional) receives the hit face or -1,
  /// `barycentrics` (optional) the weights of its 2nd and 3rd vertices. Parallel.
  std::vector<float> CastRays(const std::vector<Eigen::Vector3d>& origins,
                              const std::vector<Eigen::Vector3d>& directions, std::vector<int>* triangles = nullptr,
                              std::vector<Eigen::Vector2f>* barycentrics = nullptr) const;

 private:
  RayCaster() = default;
  // Pixel rays of the last intrinsics used (undistorting them is costly).
  std::shared_ptr<const std::vector<Eigen::Vector3d>> PixelRaysFor(const CameraIntrinsics& intrinsics) const;

  struct Impl;
  std::unique_ptr<Impl> impl_;
  mutable std::once_flag closest_once_;
  Mesh mesh_;
  Sphere bounding_sphere_;
  std::vector<Eigen::Vector3d> face_normals_;
  std::vector<int> face_of_primitive_;  // scene primitive -> mesh face
  mutable std::once_flag hull_once_;
  mutable std::once_flag edge_once_;
  mutable double mean_edge_length_ = 0;
  mutable std::vector<Eigen::Vector3d> hull_vertices_;
  // Per scene primitive, single precision, for RenderNormals: the mesh's normals at its three
  // corners and its face normal (built on first use).
  struct LeanShading {
    std::vector<Eigen::Matrix3f> corner_normals;  // columns: the normals of corners 0, 1, 2
    std::vector<Eigen::Vector3f> face_normals;
  };
  const LeanShading& lean_shading() const;
  mutable std::once_flag lean_once_;
  mutable LeanShading lean_shading_;
  mutable std::mutex rays_mutex_;
  mutable CameraIntrinsics rays_intrinsics_;
  mutable std::shared_ptr<const std::vector<Eigen::Vector3d>> rays_;
};

}  // namespace m23
