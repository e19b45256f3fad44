#include "reconstruct/synthetic.h"

#include <fmt/format.h>

#include <cmath>
#include <cstdio>
#include <random>

#include "core/file_util.h"
#include "core/json.h"
#include "core/logging.h"
#include "core/mesh_io.h"
#include "core/mesh_smoothing.h"
#include "core/progress.h"
#include "core/raycaster.h"
#include "core/shapes.h"

namespace m23 {
namespace fs = std::filesystem;

namespace {

std::string FormatDouble(double v) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%g", v);
  return buffer;
}

}  // namespace

bool IsProceduralScene(const std::string& scene) {
  return scene == "cube" || scene == "sphere" || scene == "bumpy" || scene == "vase";
}

Status SimulateOptions::Check() const {
  if (scene.empty()) return InvalidInput(std::string("scene: must be ") + kProceduralScenes + " or a mesh file");
  if (!IsProceduralScene(scene)) {
    const std::string ext = fs::path(scene).extension().string();
    if (ext != ".ply" && ext != ".obj" && ext != ".PLY" && ext != ".OBJ") {
      return InvalidInput("scene: '" + scene + "' is neither one of " + kProceduralScenes +
                          " nor a .ply/.obj mesh file");
    }
  }
  if (views < 1 || views > 1000) return InvalidInput("views: must be in [1, 1000], got " + std::to_string(views));
  if (width < 1 || width > 8192)
    return InvalidInput("width: must be in [1, 8192] pixels, got " + std::to_string(width));
  if (height < 1 || height > 8192)
    return InvalidInput("height: must be in [1, 8192] pixels, got " + std::to_string(height));
  if (!(fov_x_deg > 1 && fov_x_deg < 150))
    return InvalidInput("fov_x_deg: must be in (1, 150) degrees, got " + FormatDouble(fov_x_deg));
  if (!(noise_deg >= 0 && noise_deg < 90))
    return InvalidInput("noise_deg: must be in [0, 90) degrees, got " + FormatDouble(noise_deg));
  if (!(init_rot_deg >= 0 && init_rot_deg <= 180)) {
    return InvalidInput("init_rot_deg: must be in [0, 180] degrees, got " + FormatDouble(init_rot_deg));
  }
  if (!(init_trans_frac >= 0 && init_trans_frac <= 10)) {
    return InvalidInput("init_trans_frac: must be in [0, 10] object sizes, got " + FormatDouble(init_trans_frac));
  }
  if (smooth != "corrected" && smooth != "plain")
    return InvalidInput("smooth: must be corrected or plain, got '" + smooth + "'");
  if (!(smooth_sigma_edges > 0 && smooth_sigma_edges <= 100)) {
    return InvalidInput("smooth_sigma_edges: must be in (0, 100] edge lengths, got " +
                        FormatDouble(smooth_sigma_edges));
  }
  if (map_normals != "smooth" && map_normals != "face") {
    return InvalidInput("map_normals: must be face or smooth, got '" + map_normals + "'");
  }
  if (level < 1 || level > 8) return InvalidInput("level: must be in [1, 8], got " + std::to_string(level));
  return Status::Ok();
}

void SimulateOptions::ReadConfig(ConfigSection s) {
  s.Read("scene", &scene);
  s.Read("views", &views);
  s.Read("width", &width);
  s.Read("height", &height);
  s.Read("fov_x_deg", &fov_x_deg);
  s.Read("noise_deg", &noise_deg);
  s.Read("init_rot_deg", &init_rot_deg);
  s.Read("init_trans_frac", &init_trans_frac);
  int seed_value = static_cast<int>(seed);
  s.Read("seed", &seed_value);
  if (seed_value < 0) s.Fail("seed", "must be a non-negative integer");
  seed = static_cast<uint64_t>(seed_value);
  s.Read("smooth", &smooth);
  s.Read("smooth_sigma_edges", &smooth_sigma_edges);
  s.Read("map_normals", &map_normals);
  s.Read("level", &level);
  s.Read("tied", &tied);
}

std::string ResolveSceneName(const std::string& scene) {
  return scene == "armadillo" ? (SharedDataDir() / "meshes" / "armadillo.obj").string() : scene;
}

StatusOr<Mesh> MakeSceneMesh(const SimulateOptions& options) {
  if (options.scene == "cube") return MakeCube(1 << options.level);
  if (options.scene == "sphere") return MakeSphere(options.level);
  if (options.scene == "bumpy") return MakeBumpy(options.level);
  if (options.scene == "vase") return MakeVase(options.level);
  M23_ASSIGN_OR_RETURN(Mesh mesh, ReadMesh(options.scene));
  const int unused = RemoveUnusedVertices(&mesh);
  const int degenerate = RemoveDegenerateFaces(&mesh);
  if (unused || degenerate) {
    GetLogger("reconstruct")
        ->info("{}: removed {} unused vertices and {} degenerate faces", options.scene, unused, degenerate);
  }
  mesh.normals.clear();
  mesh.colors.clear();
  ComputeVertexNormals(&mesh);
  return mesh;
}

namespace {

// Camera centres around the object: azimuths evenly spread, elevations alternating +-20 degrees
// so that top and bottom are seen too; world +y is up.
std::vector<Rigid3d> PlaceCameras(int views, const Sphere& sphere, const CameraIntrinsics& intrinsics) {
  const double half_fov =
      std::atan(0.5 * std::min(intrinsics.width / intrinsics.fx, intrinsics.height / intrinsics.fy));
  // The bounding sphere fills 85% of the smaller image extent.
  const double distance = sphere.radius / std::sin(0.85 * half_fov);
  std::vector<Rigid3d> poses;
  for (int i = 0; i < views; ++i) {
    const double azimuth = 2 * M_PI * i / views;
    const double elevation = (views == 1 ? 0.0 : (i % 2 == 0 ? 20.0 : -20.0)) * M_PI / 180;
    const Eigen::Vector3d direction(std::cos(elevation) * std::sin(azimuth), std::sin(elevation),
                                    std::cos(elevation) * std::cos(azimuth));
    poses.push_back(LookAt(sphere.center + distance * direction, sphere.center, Eigen::Vector3d::UnitY()));
  }
  return poses;
}

Eigen::Vector3d RandomUnitVector(std::mt19937_64& rng) {
  std::normal_distribution<double> gauss(0.0, 1.0);
  Eigen::Vector3d v;
  do {
    v = {gauss(rng), gauss(rng), gauss(rng)};
  } while (v.norm() < 1e-9);
  return v.normalized();
}

// The initial pose: the true one composed with a rigid motion of the object about its centre.
Rigid3d PerturbPose(const Rigid3d& cam_from_world, const Sphere& sphere, double rot_deg, double trans,
                    std::mt19937_64& rng) {
  const Eigen::Quaterniond rotation = QuaternionFromAxisAngle(RandomUnitVector(rng) * rot_deg * M_PI / 180.0);
  const Eigen::Vector3d translation = RandomUnitVector(rng) * trans;
  // motion(x) = R (x - c) + c + t
  const Rigid3d motion(rotation, sphere.center - (rotation * sphere.center) + translation);
  return cam_from_world * motion;
}

NormalMap MakeNormalMap(const RenderedView& render, bool face_normals, double noise_deg, std::mt19937_64& rng) {
  NormalMap map;
  const cv::Mat& source = face_normals ? render.geometric_normals : render.normals;
  map.normals = cv::Mat(source.size(), CV_32FC3, cv::Scalar::all(0));
  map.mask = cv::Mat(source.size(), CV_8U, cv::Scalar(0));
  std::normal_distribution<double> gauss(0.0, noise_deg * M_PI / 180.0);
  for (int y = 0; y < source.rows; ++y) {
    for (int x = 0; x < source.cols; ++x) {
      if (!render.mask.at<uint8_t>(y, x)) continue;
      const cv::Vec3f s = source.at<cv::Vec3f>(y, x);
      Eigen::Vector3d n(s[0], s[1], s[2]);
      // A visible surface faces the camera; back faces seen through holes are not measured.
      if (n.z() >= 0) continue;
      if (noise_deg > 0) {
        const Eigen::Vector3d t1 = n.unitOrthogonal(), t2 = n.cross(t1);
        const double a = gauss(rng), b = gauss(rng);
        n = (n + std::tan(a) * t1 + std::tan(b) * t2).normalized();
      }
      map.normals.at<cv::Vec3f>(y, x) = cv::Vec3f(n.x(), n.y(), n.z());
      map.mask.at<uint8_t>(y, x) = 255;
    }
  }
  return map;
}

}  // namespace

StatusOr<SyntheticScene> Simulate(const SimulateOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
  auto log = GetLogger("reconstruct");
  SyntheticScene scene;
  M23_ASSIGN_OR_RETURN(scene.truth, MakeSceneMesh(options));
  scene.bounding_sphere = BoundingSphere(scene.truth.vertices);
  scene.mean_edge_length = MeanEdgeLength(scene.truth);
  log->info("scene {}: {} vertices, {} faces, bounding radius {:.4g}, mean edge {:.4g}", options.scene,
            scene.truth.vertices.size(), scene.truth.faces.size(), scene.bounding_sphere.radius,
            scene.mean_edge_length);

  scene.coarse = scene.truth;
  MeshSmoothingOptions smoothing;
  smoothing.sigma = options.smooth_sigma_edges * scene.mean_edge_length;
  smoothing.second_laplacian = options.smooth == "corrected";
  M23_RETURN_IF_ERROR(SmoothMesh(smoothing, &scene.coarse));

  M23_ASSIGN_OR_RETURN(auto caster, RayCaster::Create(scene.truth));
  const CameraIntrinsics intrinsics =
      CameraIntrinsics::FromFieldOfView(options.width, options.height, options.fov_x_deg);
  const bool face_normals = options.map_normals == "face";
  const std::vector<Rigid3d> poses = PlaceCameras(options.views, scene.bounding_sphere, intrinsics);
  std::mt19937_64 rng(options.seed);
  const double size = 2 * scene.bounding_sphere.radius;
  Progress progress("rendering views", options.views);
  Rigid3d shared_motion;
  for (int i = 0; i < options.views; ++i) {
    SyntheticView view;
    view.intrinsics = intrinsics;
    view.cam_from_world_true = poses[i];
    // Tied views share the first view's object motion; the draw is made for every view either way,
    // so the noise of the maps is the same with and without `tied`.
    const Rigid3d perturbed =
        PerturbPose(poses[i], scene.bounding_sphere, options.init_rot_deg, options.init_trans_frac * size, rng);
    if (i == 0) shared_motion = poses[0].Inverse() * perturbed;
    view.cam_from_world_init = options.tied ? poses[i] * shared_motion : perturbed;
    const RenderedView render = caster->Render(intrinsics, poses[i]);
    view.normal_map = MakeNormalMap(render, face_normals, options.noise_deg, rng);
    const int valid = cv::countNonZero(view.normal_map.mask);
    if (valid == 0) return Failed("view " + std::to_string(i) + ": the object is not visible");
    log->debug("view {}: {} valid pixels", i, valid);
    scene.views.push_back(std::move(view));
    progress.Step();
  }
  return scene;
}

Status WriteSyntheticScene(const SyntheticScene& scene, const SimulateOptions& options, const fs::path& dir) {
  M23_RETURN_IF_ERROR(EnsureDirectory(dir));
  M23_RETURN_IF_ERROR(WriteMeshPly(dir / "truth.ply", scene.truth));
  M23_RETURN_IF_ERROR(WriteMeshPly(dir / "coarse.ply", scene.coarse));
  for (size_t i = 0; i < scene.views.size(); ++i) {
    const fs::path view_dir = dir / "views" / ViewDirName(static_cast<int>(i));
    M23_RETURN_IF_ERROR(EnsureDirectory(view_dir));
    const SyntheticView& view = scene.views[i];
    M23_RETURN_IF_ERROR(WriteNormalMap(view_dir / "normals.exr", view.normal_map));
    M23_RETURN_IF_ERROR(WriteMask(view_dir / "mask.png", view.normal_map.mask));
    const Json camera = {{"intrinsics", CameraIntrinsicsToJson(view.intrinsics)},
                         {"cam_from_world_true", Rigid3dToJson(view.cam_from_world_true)},
                         {"cam_from_world_init", Rigid3dToJson(view.cam_from_world_init)},
                         {"tied", options.tied}};
    M23_RETURN_IF_ERROR(WriteJsonFile(view_dir / "camera.json", camera));
  }
  const Json meta = {
      {"schema", "merge23d.synthetic/1"},
      {"options",
       {{"scene", options.scene},
        {"views", options.views},
        {"width", options.width},
        {"height", options.height},
        {"fov_x_deg", options.fov_x_deg},
        {"noise_deg", options.noise_deg},
        {"init_rot_deg", options.init_rot_deg},
        {"init_trans_frac", options.init_trans_frac},
        {"seed", options.seed},
        {"smooth", options.smooth},
        {"smooth_sigma_edges", options.smooth_sigma_edges},
        {"map_normals", options.map_normals},
        {"tied", options.tied},
        {"level", options.level}}},
      {"bounding_sphere",
       {{"center",
         {scene.bounding_sphere.center.x(), scene.bounding_sphere.center.y(), scene.bounding_sphere.center.z()}},
        {"radius", scene.bounding_sphere.radius}}},
      {"object_size", 2 * scene.bounding_sphere.radius},
      {"mean_edge_length", scene.mean_edge_length},
      {"truth", "truth.ply"},
      {"coarse", "coarse.ply"},
      {"views", static_cast<int>(scene.views.size())}};
  // scene.json last: its presence says the scene is complete.
  return WriteJsonFile(dir / "scene.json", meta);
}

std::string ViewDirName(int index) {
  return fmt::format("{:03d}", index);
}

StatusOr<ViewCamera> ReadViewCamera(const fs::path& camera_json) {
  M23_ASSIGN_OR_RETURN(const Json json, ReadJsonFile(camera_json));
  const std::string context = camera_json.string();
  ViewCamera camera;
  Json intrinsics, init;
  M23_RETURN_IF_ERROR(GetJsonField(json, "intrinsics", context, &intrinsics));
  M23_ASSIGN_OR_RETURN(camera.intrinsics, CameraIntrinsicsFromJson(intrinsics, context + " intrinsics"));
  M23_RETURN_IF_ERROR(GetJsonField(json, "cam_from_world_init", context, &init));
  M23_ASSIGN_OR_RETURN(camera.cam_from_world_init, Rigid3dFromJson(init, context + " cam_from_world_init"));
  if (json.contains("cam_from_world_true")) {
    M23_ASSIGN_OR_RETURN(Rigid3d truth, Rigid3dFromJson(json["cam_from_world_true"], context + " cam_from_world_true"));
    camera.cam_from_world_true = truth;
  }
  if (json.contains("tied")) {
    if (!json["tied"].is_boolean()) return InvalidInput(context + ": tied: expected true or false");
    camera.tied = json["tied"].get<bool>();
  }
  return camera;
}

}  // namespace m23
