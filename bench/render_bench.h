// Benchmark of the ray-cast renderer: rays per second on a ~100k-triangle mesh, next to the
// floor it is built on (Embree's rtcIntersect1 on the same rays, nothing assembled) in the same run.
#pragma once

#include <string>
#include <vector>

#include "core/camera.h"
#include "core/geometry.h"
#include "core/json.h"
#include "core/mesh.h"
#include "core/status.h"

namespace m23::bench {

struct RenderBenchOptions {
  /// Mesh to render; empty: the armadillo from the shared data when present, else the
  /// procedural bumpy shell (82k triangles).
  std::string mesh;
  int width = 1024;  ///< Image size (> 0).
  int height = 1024;
  int repeats = 20;  ///< Renders per pose set (>= 1).

  Status Check() const;
};

/// Runs the benchmark and returns its measurements (also logged): `triangles`,
/// `build_seconds`, `rays_per_second` (our Render, full outputs), `raw_rays_per_second` (Embree
/// alone, rtcIntersect1), `raw_packet_rays_per_second` (Embree alone, rtcIntersect8 on 8
/// neighbouring pixels) and `ratio_to_raw`.
StatusOr<Json> RunRenderBench(const RenderBenchOptions& options);

/// Embree alone on `mesh` (one scene built for both): every pixel's primary ray of `k` from each
/// pose in turn, `repeats` renders in all on every core, nothing assembled but a hit count.
struct RawEmbreeRates {
  double one_at_a_time = 0;  ///< Rays per second, rtcIntersect1.
  double in_packets = 0;     ///< Rays per second, rtcIntersect8 on 8 neighbouring pixels.
};
StatusOr<RawEmbreeRates> RawEmbreeRaysPerSecond(const Mesh& mesh, const CameraIntrinsics& k,
                                                const std::vector<Rigid3d>& poses, int repeats);

}  // namespace m23::bench
