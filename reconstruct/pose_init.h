// Rough initial poses for the alignment from 2D-3D point correspondences a user picked (a pixel
// of the normal map and the mesh point it shows), by OpenCV's solvePnP.
#pragma once

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "core/camera.h"
#include "core/geometry.h"
#include "core/json.h"
#include "core/status.h"

namespace m23 {

struct PointCorrespondence {
  Eigen::Vector2d pixel;  ///< In the map, OpenCV convention (pixel centres at integers).
  Eigen::Vector3d point;  ///< On the mesh, world (mesh) frame.
};

struct PoseFromPoints {
  Rigid3d cam_from_world;
  double rms_reprojection_px = 0;  ///< Of the correspondences at the solved pose.
  double max_reprojection_px = 0;
};

/// Solves the camera pose from four or more correspondences (SQPnP, then Levenberg-Marquardt
/// refinement). Errors: fewer than 4, points all on one line, a solution that puts a point
/// behind the camera.
StatusOr<PoseFromPoints> SolvePoseFromPoints(const std::vector<PointCorrespondence>& points,
                                             const CameraIntrinsics& intrinsics);

/// Reads {"view name": [{"pixel": [u, v], "point": [x, y, z]}, ...], ...}; errors name the file,
/// the view and the entry.
StatusOr<std::map<std::string, std::vector<PointCorrespondence>>> ReadPointCorrespondences(
    const std::filesystem::path& path);

}  // namespace m23
