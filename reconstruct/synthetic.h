// Synthetic scenes with ground truth: a truth mesh, the coarse input made from it by the
// paper's smoothing protocol, and normal maps rendered from known cameras with noise and
// perturbed initial poses. Written by `merge23d simulate`; read by every test and benchmark that
// needs ground truth.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "core/camera.h"
#include "core/config.h"
#include "core/geometry.h"
#include "core/image_io.h"
#include "core/mesh.h"
#include "core/status.h"

namespace m23 {

struct SimulateOptions {
  /// `cube`, `sphere`, `bumpy`, `vase` (core/shapes.h), or the path of a .ply/.obj mesh.
  std::string scene = "bumpy";
  /// Number of views (>= 1), spread around the object.
  int views = 4;
  /// Normal-map size in pixels (each > 0, at most 8192).
  int width = 1024;
  int height = 768;
  /// Horizontal field of view of the cameras, degrees (in (1, 150)).
  double fov_x_deg = 40.0;
  /// Noise of the normal maps: standard deviation, per tangent axis, of a random tilt of each
  /// pixel's normal, degrees (>= 0).
  double noise_deg = 1.0;
  /// Error of each view's initial pose: a rotation about the object's centre by exactly this
  /// angle about a random axis, degrees (>= 0).
  double init_rot_deg = 0.0;
  /// ... and a translation of this length times the object size (bounding-sphere diameter), in
  /// a random direction (>= 0).
  double init_trans_frac = 0.0;
  /// Seed of every random choice; the same seed gives the same bytes.
  uint64_t seed = 1;
  /// Coarse-mesh smoothing: `corrected` (trimesh2's v + d - G(d)) or `plain` (v + d).
  std::string smooth = "corrected";
  /// Smoothing width in mean edge lengths of the truth (> 0); the paper uses 4.
  double smooth_sigma_edges = 4.0;
  /// Normals drawn into the maps: `face` (each face's own normal: the normals of the surface the
  /// evaluation measures, and the only choice that is the normal field of some surface) or
  /// `smooth` (interpolated vertex normals, as smooth shading draws them; no surface has both the
  /// truth's positions and these normals, so the truth's faces are not recoverable from them:
  /// docs/algorithms.md).
  std::string map_normals = "face";
  /// Views tied by a rig (a turntable and one camera): one initial-pose error, an object motion
  /// drawn once from init_rot_deg and init_trans_frac, shared by every view, and camera.json says
  /// `"tied": true` so that the merge pipeline aligns the views jointly. Otherwise each view's
  /// error is drawn on its own.
  bool tied = false;
  /// Subdivision level of the procedural scenes (cube cells = 2^level; sphere and bumpy are
  /// icospheres of 20 * 4^level faces), in [1, 8].
  int level = 6;

  Status Check() const;
  /// Reads the `[simulate]` table of a TOML file (fields named as above).
  void ReadConfig(ConfigSection section);
};

/// One simulated view.
struct SyntheticView {
  CameraIntrinsics intrinsics;
  Rigid3d cam_from_world_true;
  Rigid3d cam_from_world_init;
  NormalMap normal_map;
};

/// A whole synthetic scene.
struct SyntheticScene {
  Mesh truth;
  Mesh coarse;
  Sphere bounding_sphere;  ///< Of the truth: the unit of geometric errors.
  double mean_edge_length = 0;
  std::vector<SyntheticView> views;
};

/// A scene name as the benchmarks take it: `armadillo` is the shared data's armadillo
/// (SharedDataDir()/meshes/armadillo.obj); any other name is returned as it is.
std::string ResolveSceneName(const std::string& scene);

/// Builds the truth mesh of a scene name (procedural) or reads it (a path).
StatusOr<Mesh> MakeSceneMesh(const SimulateOptions& options);

/// The procedural scenes' names, for messages and help.
inline constexpr char kProceduralScenes[] = "cube, sphere, bumpy, vase";
/// True for one of kProceduralScenes (made by MakeSceneMesh, not read from a file).
bool IsProceduralScene(const std::string& scene);

/// Simulates everything in memory.
StatusOr<SyntheticScene> Simulate(const SimulateOptions& options);

/// Writes DIR/truth.ply, DIR/coarse.ply, DIR/scene.json and DIR/views/NNN/{normals.exr,
/// normals.json, normals_preview.png, mask.png, camera.json}.
Status WriteSyntheticScene(const SyntheticScene& scene, const SimulateOptions& options,
                           const std::filesystem::path& dir);

/// Name of view `index`'s directory under DIR/views: "000", "001", ...
std::string ViewDirName(int index);

/// Reads a view directory's camera.json.
struct ViewCamera {
  CameraIntrinsics intrinsics;
  Rigid3d cam_from_world_init;
  std::optional<Rigid3d> cam_from_world_true;  ///< Present for simulated views.
  /// The views' relative poses are known (a rig's); only the object's pose is not: the views are
  /// aligned jointly (AlignRigidly). camera.json's optional `tied`.
  bool tied = false;
};
StatusOr<ViewCamera> ReadViewCamera(const std::filesystem::path& camera_json);

}  // namespace m23
