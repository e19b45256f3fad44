#include "bench/render_bench.h"

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <opencv2/core/utility.hpp>

#include "core/embree_util.h"
#include "core/file_util.h"
#include "core/logging.h"
#include "core/mesh_io.h"
#include "core/raycaster.h"
#include "core/shapes.h"

namespace m23::bench {
namespace {

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

std::string DefaultMeshPath() {
  const auto path = SharedDataDir() / "meshes" / "armadillo.obj";
  std::error_code ec;
  return std::filesystem::exists(path, ec) ? path.string() : "";
}

}  // namespace

Status RenderBenchOptions::Check() const {
  if (width < 1 || height < 1) return InvalidInput("resolution: width and height must be positive");
  if (repeats < 1) return InvalidInput("repeats: must be at least 1");
  return Status::Ok();
}

StatusOr<Json> RunRenderBench(const RenderBenchOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
  auto log = GetLogger("bench");
  Mesh mesh;
  std::string source = options.mesh.empty() ? DefaultMeshPath() : options.mesh;
  if (source.empty()) {
    mesh = MakeBumpy(6);
    source = "procedural bumpy (shared armadillo not found)";
  } else {
    M23_ASSIGN_OR_RETURN(mesh, ReadMesh(source));
  }
  const auto build_start = std::chrono::steady_clock::now();
  M23_ASSIGN_OR_RETURN(auto caster, RayCaster::Create(mesh));
  const double build_seconds = Seconds(build_start);

  const Sphere sphere = BoundingSphere(mesh.vertices);
  const CameraIntrinsics k = CameraIntrinsics::FromFieldOfView(options.width, options.height, 40);
  const double distance = sphere.radius / std::sin(0.85 * std::atan(0.5 * k.width / k.fx));
  std::vector<Rigid3d> poses;
  for (int i = 0; i < 8; ++i) {
    const double a = 2 * M_PI * i / 8;
    poses.push_back(LookAt(sphere.center + distance * Eigen::Vector3d(std::sin(a), 0.3, std::cos(a)).normalized(),
                           sphere.center, Eigen::Vector3d::UnitY()));
  }
  caster->Render(k, poses[0]);  // warm-up: pixel rays, threads

  const int64_t rays_per_render = static_cast<int64_t>(k.width) * k.height;
  auto start = std::chrono::steady_clock::now();
  int64_t hits = 0;
  for (int r = 0; r < options.repeats; ++r) hits += cv::countNonZero(caster->Render(k, poses[r % poses.size()]).mask);
  const double ours = static_cast<double>(rays_per_render) * options.repeats / Seconds(start);

  // The reference: the same rays straight into Embree on a scene of its own, no outputs
  // assembled: the floor our renderer is built on.
  M23_ASSIGN_OR_RETURN(const RawEmbreeRates rates, RawEmbreeRaysPerSecond(mesh, k, poses, options.repeats));
  const double raw = rates.one_at_a_time, raw_packets = rates.in_packets;

  const Json result = {
      {"benchmark", "render"},
      {"mesh", source},
      {"triangles", mesh.faces.size()},
      {"resolution", std::to_string(k.width) + "x" + std::to_string(k.height)},
      {"renders", options.repeats},
      {"hit_fraction", static_cast<double>(hits) / static_cast<double>(rays_per_render * options.repeats)},
      {"build_seconds", build_seconds},
      {"rays_per_second", ours},
      {"raw_rays_per_second", raw},
      {"raw_packet_rays_per_second", raw_packets},
      {"ratio_to_raw", ours / raw}};
  log->info(
      "render: {:.3g} rays/s with depth, normals, ids and barycentrics; Embree alone {:.3g} rays/s one at a time "
      "(rtcIntersect1), {:.3g} in packets of 8; ratio {:.2f}",
      ours, raw, raw_packets, ours / raw);
  return result;
}

StatusOr<RawEmbreeRates> RawEmbreeRaysPerSecond(const Mesh& mesh, const CameraIntrinsics& k,
                                                const std::vector<Rigid3d>& poses, int repeats) {
  if (poses.empty() || repeats < 1) return InvalidInput("raw Embree rays: no pose or no repeat");
  Mesh cleaned = mesh;
  RemoveDegenerateFaces(&cleaned);
  std::vector<float> positions;
  for (const auto& v : cleaned.vertices)
    for (int c = 0; c < 3; ++c) positions.push_back(static_cast<float>(v[c]));
  std::vector<uint32_t> indices;
  for (const auto& f : cleaned.faces)
    for (int c = 0; c < 3; ++c) indices.push_back(static_cast<uint32_t>(f[c]));
  const embree::ScenePtr scene =
      embree::MakeTriangleScene(positions.data(), cleaned.vertices.size(), indices.data(), cleaned.faces.size());
  if (!scene) return Failed("raw Embree rays: Embree could not build the scene");
  const auto pixel_rays = k.PixelRays();
  auto cast_all = [&](const Rigid3d& pose, bool packets) {
    const Rigid3d world_from_cam = pose.Inverse();
    const Eigen::Matrix3f rotation = world_from_cam.RotationMatrix().cast<float>();
    const Eigen::Vector3f origin = world_from_cam.translation.cast<float>();
    std::atomic<int64_t> count{0};
    cv::parallel_for_(cv::Range(0, k.height), [&](const cv::Range& rows) {
      int64_t local = 0;
      Eigen::Vector3f directions[embree::kPacketRays];
      embree::Hit hits[embree::kPacketRays];
      for (int y = rows.start; y < rows.end; ++y) {
        for (int x0 = 0; x0 < k.width; x0 += embree::kPacketRays) {
          const int n = std::min(embree::kPacketRays, k.width - x0);
          for (int i = 0; i < n; ++i)
            directions[i] = rotation * pixel_rays[static_cast<size_t>(y) * k.width + x0 + i].cast<float>();
          embree::IntersectRays(scene.get(), origin, directions, n, hits, packets);
          for (int i = 0; i < n; ++i) local += std::isfinite(hits[i].t);
        }
      }
      count += local;
    });
    return count.load();
  };
  RawEmbreeRates rates;
  for (bool packets : {false, true}) {
    cast_all(poses[0], packets);  // warm-up
    const auto start = std::chrono::steady_clock::now();
    for (int r = 0; r < repeats; ++r) cast_all(poses[r % poses.size()], packets);
    (packets ? rates.in_packets : rates.one_at_a_time) =
        static_cast<double>(k.width) * k.height * repeats / Seconds(start);
  }
  return rates;
}

}  // namespace m23::bench
