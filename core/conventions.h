// The project's conventions, in code. docs/conventions.md explains them; this is the one place
// that converts from each foreign convention.
//
//  - Camera frame: OpenCV's, x right, y down, z forward (into the scene).
//  - Normals: unit vectors pointing out of the surface; in a normal map, expressed in the camera
//    frame of that view, so visible surfaces have n.z < 0.
//  - Light directions: unit vectors from the surface toward the light.
#pragma once

#include <Eigen/Core>

namespace m23 {

/// Name written into normal-map sidecars, and checked when reading them.
inline constexpr const char* kNormalFrameName = "opencv_camera: x right, y down, z forward; unit outward normals";

/// From a frame with x right, y up, z toward the viewer (DiLiGenT, the UW set, RTI tools, OpenGL
/// eye space) to ours: (x, y, z) -> (x, -y, -z). Applies to normals and light directions alike.
inline Eigen::Vector3d FromYUpZTowardViewer(const Eigen::Vector3d& v) {
  return {v.x(), -v.y(), -v.z()};
}

/// The inverse of FromYUpZTowardViewer (the same map, which is its own inverse), for exports.
inline Eigen::Vector3d ToYUpZTowardViewer(const Eigen::Vector3d& v) {
  return FromYUpZTowardViewer(v);
}

}  // namespace m23
