// Embree handles and the one-ray query, shared by the ray caster and the renderer benchmark.
// Private to .cc files: never include this from a public header.
#pragma once

#include <embree3/rtcore.h>

#include <Eigen/Core>
#include <limits>
#include <memory>

namespace m23::embree {

struct SceneDeleter {
  void operator()(RTCSceneTy* scene) const { rtcReleaseScene(scene); }
};
/// RAII for an Embree scene.
using ScenePtr = std::unique_ptr<RTCSceneTy, SceneDeleter>;

/// The process's one Embree device (it owns the thread pool); null if Embree failed.
RTCDevice SharedDevice();

/// The first hit of one ray: t in units of the direction's length (infinity when none),
/// the primitive, and the barycentric weights of its 2nd and 3rd vertices.
struct Hit {
  float t = std::numeric_limits<float>::infinity();
  unsigned primitive = RTC_INVALID_GEOMETRY_ID;
  float u = 0, v = 0;
};
Hit Intersect(RTCScene scene, const Eigen::Vector3f& origin, const Eigen::Vector3f& direction);

/// Rays in one packet (rtcIntersect8, for coherent rays such as neighbouring pixels' primary
/// rays): the first hit of each of directions[0..count), count in [0, 8], from one origin, into
/// hits[0..count), as Intersect gives them. A non-finite or zero ray hits nothing.
constexpr int kPacketRays = 8;
void IntersectPacket(RTCScene scene, const Eigen::Vector3f& origin, const Eigen::Vector3f* directions, int count,
                     Hit* hits);

/// The same rays cast in one packet (`packets`) or one at a time (Intersect each): hits[0..count).
void IntersectRays(RTCScene scene, const Eigen::Vector3f& origin, const Eigen::Vector3f* directions, int count,
                   Hit* hits, bool packets);

/// A committed scene of one triangle geometry (float32 xyz per vertex, three indices per face);
/// null on failure.
ScenePtr MakeTriangleScene(const float* positions, size_t vertex_count, const uint32_t* indices, size_t face_count);

}  // namespace m23::embree
