// The photometric solvers on blocks of pixels (internal to m23_photometric; RunPhotometricStereo
// is the interface). A block is up to kBlockPixels consecutive pixels of one row. Each stage walks
// the lights for 8 pixels at a time with its sums in registers, on float arrays laid out
// [light][pixel] (docs/photometric-stereo.md, "How the solver runs"):
//   1. radiometry: ambient, clipping, noise floor, intensity, near-light fall-off, channel mean;
//   2. the least-squares normal equations of every pixel over its usable samples, solved 3x3;
//   3. robust only: the residuals of that fit; a pixel whose usable samples all lie within the
//      Tukey cut at the minimum scale and are all predicted lit keeps the fit (IRLS from it could
//      only reweight inliers); the others, and only they, run the per-pixel robust solve;
//   4. albedo per channel along the normal, inlier count and residual, with the final weights.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "reconstruct/photometric/photometric_stereo.h"

namespace m23::ps_internal {

constexpr int kBlockPixels = 64;

/// What every block of a view shares, computed once per run.
struct ViewConstants {
  int lights = 0;
  int channels = 0;
  bool robust = false;
  bool near_light = false;
  std::vector<float> lx, ly, lz;          ///< Distant directions toward each light.
  std::vector<Eigen::Vector3d> position;  ///< Near lights: positions in the camera frame.
  std::vector<float> inv_intensity;       ///< [light * 3 + channel], B, G, R (mono: 3 / sum).
  std::vector<float> saturation;          ///< Per light: a channel at or above is clipped.
  std::vector<float> floor;               ///< Per light: the channel sum below is noise.
  PsOptions options;

  static ViewConstants Make(const PsOptions& options, const LightSet& lights, const ImageStack& stack);
};

/// One block's pixels: row pointers of every light at the block's first pixel.
struct BlockInput {
  int count = 0;                            ///< Pixels, 1..kBlockPixels.
  const uint16_t* const* rows = nullptr;    ///< Per light, `channels` interleaved values a pixel.
  const uint16_t* ambient = nullptr;        ///< Or null.
  const uint8_t* mask = nullptr;            ///< Or null (every pixel).
  const Eigen::Vector3f* points = nullptr;  ///< Near lights: each pixel's surface point.
};

/// Where a block's results go: pointers at the block's first pixel of each output row.
struct BlockOutput {
  float* normals = nullptr;     ///< 3 a pixel.
  float* albedo = nullptr;      ///< `channels` a pixel.
  float* confidence = nullptr;  ///< 1 a pixel.
  uint8_t* mask = nullptr;      ///< 255 where solved.
};

/// Counters summed over blocks.
struct BlockTotals {
  int64_t pixels = 0;
  int64_t rejected = 0;
  int64_t robust_pixels = 0;  ///< Pixels that needed the per-pixel robust solve.
  double inliers = 0;
  double residual = 0;
};

/// Per-thread scratch and the stages above.
class BlockSolver {
 public:
  explicit BlockSolver(const ViewConstants& view);
  void Solve(const BlockInput& in, const BlockOutput& out, BlockTotals* totals);

 private:
  const ViewConstants& v_;
  // [light][pixel] arrays, kBlockPixels a light.
  std::vector<float> g_, c_, u_, w_, lx_, ly_, lz_, fall_;
  // [pixel] arrays.
  std::vector<float> bx_, by_, bz_, nx_, ny_, nz_, rho_, sums_;
  // The per-pixel robust solve's samples.
  std::vector<Eigen::Vector3d> pl_;
  std::vector<double> pg_, pw_, presidual_, pscratch_, pkept_;
  std::vector<int> porder_;
};

}  // namespace m23::ps_internal
