#include "core/embree_util.h"

#include <algorithm>

namespace m23::embree {

RTCDevice SharedDevice() {
  struct DeviceDeleter {
    void operator()(RTCDeviceTy* device) const { rtcReleaseDevice(device); }
  };
  static std::unique_ptr<RTCDeviceTy, DeviceDeleter> device(rtcNewDevice(nullptr));
  return device.get();
}

Hit Intersect(RTCScene scene, const Eigen::Vector3f& origin, const Eigen::Vector3f& direction) {
  // Embree trusts its rays: a non-finite one can come back with a garbage primitive id.
  if (!origin.allFinite() || !direction.allFinite() || direction.isZero()) return Hit{};
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRayHit ray_hit;
  ray_hit.ray.org_x = origin.x();
  ray_hit.ray.org_y = origin.y();
  ray_hit.ray.org_z = origin.z();
  ray_hit.ray.dir_x = direction.x();
  ray_hit.ray.dir_y = direction.y();
  ray_hit.ray.dir_z = direction.z();
  ray_hit.ray.tnear = 0;
  ray_hit.ray.tfar = std::numeric_limits<float>::infinity();
  ray_hit.ray.mask = static_cast<unsigned>(-1);
  ray_hit.ray.flags = 0;
  ray_hit.ray.time = 0;
  ray_hit.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  ray_hit.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(scene, &context, &ray_hit);
  Hit hit;
  if (ray_hit.hit.geomID == RTC_INVALID_GEOMETRY_ID) return hit;
  hit.t = ray_hit.ray.tfar;
  hit.primitive = ray_hit.hit.primID;
  hit.u = ray_hit.hit.u;
  hit.v = ray_hit.hit.v;
  return hit;
}

void IntersectPacket(RTCScene scene, const Eigen::Vector3f& origin, const Eigen::Vector3f* directions, int count,
                     Hit* hits) {
  alignas(32) int valid[kPacketRays];
  alignas(32) RTCRayHit8 packet;
  const bool origin_finite = origin.allFinite();
  for (int i = 0; i < kPacketRays; ++i) {
    const bool active =
        i < count && origin_finite && directions[i].allFinite() && !directions[i].isZero();  // as Intersect
    valid[i] = active ? -1 : 0;
    const Eigen::Vector3f d = active ? directions[i] : Eigen::Vector3f(0, 0, 1);
    packet.ray.org_x[i] = origin.x();
    packet.ray.org_y[i] = origin.y();
    packet.ray.org_z[i] = origin.z();
    packet.ray.dir_x[i] = d.x();
    packet.ray.dir_y[i] = d.y();
    packet.ray.dir_z[i] = d.z();
    packet.ray.tnear[i] = 0;
    packet.ray.tfar[i] = std::numeric_limits<float>::infinity();
    packet.ray.mask[i] = static_cast<unsigned>(-1);
    packet.ray.flags[i] = 0;
    packet.ray.time[i] = 0;
    packet.hit.geomID[i] = RTC_INVALID_GEOMETRY_ID;
    packet.hit.instID[0][i] = RTC_INVALID_GEOMETRY_ID;
  }
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  rtcIntersect8(valid, scene, &context, &packet);
  for (int i = 0; i < count; ++i) {
    hits[i] = Hit{};
    if (!valid[i] || packet.hit.geomID[i] == RTC_INVALID_GEOMETRY_ID) continue;
    hits[i].t = packet.ray.tfar[i];
    hits[i].primitive = packet.hit.primID[i];
    hits[i].u = packet.hit.u[i];
    hits[i].v = packet.hit.v[i];
  }
}

void IntersectRays(RTCScene scene, const Eigen::Vector3f& origin, const Eigen::Vector3f* directions, int count,
                   Hit* hits, bool packets) {
  if (packets) {
    IntersectPacket(scene, origin, directions, count, hits);
    return;
  }
  for (int i = 0; i < count; ++i) hits[i] = Intersect(scene, origin, directions[i]);
}

ScenePtr MakeTriangleScene(const float* positions, size_t vertex_count, const uint32_t* indices, size_t face_count) {
  RTCDevice device = SharedDevice();
  if (!device) return nullptr;
  ScenePtr scene(rtcNewScene(device));
  // Medium (Embree's default, a binned SAH build) rather than high (spatial splits): on the
  // armadillo the renders and the alignment's lean renders take the same time with either, at
  // 50,000 and at 1,000,000 vertices, and the build of 2,000,000 triangles takes 0.6 s instead
  // of 1.4 s; the merge builds two scenes per enhancement step.
  rtcSetSceneBuildQuality(scene.get(), RTC_BUILD_QUALITY_MEDIUM);
  RTCGeometry geometry = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
  auto* vertex_buffer = static_cast<float*>(
      rtcSetNewGeometryBuffer(geometry, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), vertex_count));
  auto* index_buffer = static_cast<uint32_t*>(
      rtcSetNewGeometryBuffer(geometry, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(uint32_t), face_count));
  if (!vertex_buffer || !index_buffer) {
    rtcReleaseGeometry(geometry);
    return nullptr;
  }
  std::copy(positions, positions + 3 * vertex_count, vertex_buffer);
  std::copy(indices, indices + 3 * face_count, index_buffer);
  rtcCommitGeometry(geometry);
  rtcAttachGeometry(scene.get(), geometry);
  rtcReleaseGeometry(geometry);
  rtcCommitScene(scene.get());
  if (rtcGetDeviceError(device) != RTC_ERROR_NONE) return nullptr;
  return scene;
}

}  // namespace m23::embree
