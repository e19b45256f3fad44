// Photometric stereo: normals and albedo of a view from images under known lights, streamed in
// bands of rows so that peak memory does not grow with the number of lights.
//
// Model (docs/photometric-stereo.md): after radiometric correction, the value of pixel p under
// light i in channel c is I_ic = rho_c * max(0, l_i . n), with l_i the unit direction toward the
// light in the camera frame (docs/conventions.md) and n the outward unit normal. Solvers:
//  - "l2": Woodham (1980), least squares of b = rho n over every usable sample.
//  - "robust": rank-dropping initialisation (darkest and brightest usable samples left out), then
//    iteratively reweighted least squares with Tukey's biweight (Beaton and Tukey 1974), scale from
//    the median absolute residual; samples of weight zero are outliers (shadows, highlights).
// Colour: the normal is solved from the mean of the channels (all channels jointly), then the
// albedo of each channel by least squares along that normal over the same inliers.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "core/camera.h"
#include "core/image_io.h"
#include "core/options.h"
#include "core/row_image.h"
#include "core/status.h"
#include "lights/lights.h"

namespace m23 {

/// A linear image as a decoder hands it over.
struct LinearImage {
  cv::Mat image;                 ///< CV_16UC1 or CV_16UC3 (B, G, R), proportional to radiance.
  int saturation_level = 65535;  ///< Value at and above which the sensor clipped (> 0).
};

/// Decodes one file into a linear image (RAW, 8-bit with the inverse sRGB curve, 16-bit linear).
/// The photometric library does not decode itself: reconstruct depends on core only, so the caller
/// (apps, tests) wraps drivers/camera's DecodeImage in a lambda (tests/reconstruct/photometric/decoder.h).
/// OpenImageFiles calls it from several threads at once.
using ImageDecoder = std::function<StatusOr<LinearImage>(const std::filesystem::path&)>;

/// Where the images of one view come from, band by band. Implementations: InMemoryImageStack,
/// the disk-backed stack of OpenImageFiles, and the benchmark's generator.
class ImageStack {
 public:
  virtual ~ImageStack() = default;
  virtual int width() const = 0;
  virtual int height() const = 0;
  virtual int channels() const = 0;  ///< 1 or 3 (B, G, R).
  virtual int lights() const = 0;
  /// Clipping level of image `light` (> 0).
  virtual int saturation_level(int light) const = 0;
  virtual bool has_ambient() const = 0;
  /// Fills `images` (one CV_16UC(channels) Mat of `rows` x width per light) and, when there is an
  /// ambient frame, `ambient`, with rows [y0, y0 + rows). Called from one thread at a time.
  virtual Status ReadRows(int y0, int rows, std::vector<cv::Mat>* images, cv::Mat* ambient) = 0;
};

/// A stack of whole images held in memory (tests, small data).
class InMemoryImageStack : public ImageStack {
 public:
  /// All images CV_16UC1 or all CV_16UC3, one size; `ambient` empty or like them.
  static StatusOr<std::unique_ptr<InMemoryImageStack>> Create(std::vector<cv::Mat> images, cv::Mat ambient = {},
                                                              int saturation_level = 65535);
  int width() const override { return images_[0].cols; }
  int height() const override { return images_[0].rows; }
  int channels() const override { return images_[0].channels(); }
  int lights() const override { return static_cast<int>(images_.size()); }
  int saturation_level(int) const override { return saturation_level_; }
  bool has_ambient() const override { return !ambient_.empty(); }
  Status ReadRows(int y0, int rows, std::vector<cv::Mat>* images, cv::Mat* ambient) override;

 private:
  std::vector<cv::Mat> images_;
  cv::Mat ambient_;
  int saturation_level_ = 65535;
};

/// The frames of a view as a stack, `files` one per light and the `ambient` frame when not empty.
///  - By rows, when `open_rows` is given and opens every frame (core/row_image.h; PNG and TIFF
///    through image/row_decode.h): nothing is decoded until the solve asks for a band, and then a
///    band of every frame on `threads` threads (0: one a core) while the previous bands are
///    solved. Peak memory is the solve's ring of bands; no scratch file. Bands must be read in
///    order from the top (RunPhotometricStereo does).
///  - Otherwise (a RAW or JPEG among them, or no `open_rows`): each frame decoded whole by `decode`
///    into a scratch file under `scratch_dir`, laid out in bands of `band_rows` rows so that each
///    band of all frames is read back contiguously; the file is unlinked at once and gone with the
///    stack. The first frame decoded sets the shape, the others on `threads` threads, each
///    holding one decoded image: peak memory is `threads` decoded images.
/// Errors name the file: unreadable, or of another size or channel count than the first (the
/// first such file of the list).
StatusOr<std::unique_ptr<ImageStack>> OpenImageFiles(const std::vector<std::filesystem::path>& files,
                                                     const std::filesystem::path& ambient, const ImageDecoder& decode,
                                                     const std::filesystem::path& scratch_dir, int band_rows = 64,
                                                     int threads = 0, const RowReaderOpener& open_rows = {});

/// Changes whenever RunPhotometricStereo's output changes for the same inputs and options, so that
/// results computed before are not taken for current (the `process` step hashes carry it).
/// 2: the block solver with the least-squares test and the consensus start (issue 17).
inline constexpr int kPsSolverRevision = 2;

/// Options of RunPhotometricStereo. Every field has a default; Check() names a bad one.
struct PsOptions {
  /// "l2" (Woodham) or "robust" (rank-dropping start, then Tukey IRLS).
  std::string method = "robust";
  /// A sample is unusable when any channel reaches this fraction of its image's saturation level,
  /// in (0, 1].
  double saturation_fraction = 0.98;
  /// ... or when the mean of its channels, after ambient subtraction and before the intensity
  /// division, is below this fraction of the saturation level (noise floor), in [0, 1).
  double noise_floor_fraction = 0.002;
  /// Pixels with fewer usable (l2) or inlier (robust) samples are masked out, >= 3.
  int min_inliers = 3;
  /// robust: fraction of the usable samples, darkest first, left out of the initial fit, [0, 0.8].
  double drop_dark_fraction = 0.2;
  /// robust: fraction of the usable samples, brightest first, left out of the initial fit, [0, 0.8].
  double drop_bright_fraction = 0.25;
  /// robust: reweighting iterations after the initial fit (0: rank dropping only), [0, 50].
  int irls_iterations = 10;
  /// robust: Tukey's constant in units of the residual scale, > 0. 4.685 gives 95% Gaussian
  /// efficiency; 3.0 measured better on shadows and highlights (docs/photometric-stereo.md).
  double tukey_c = 3.0;
  /// robust: lower bound of the residual scale, as a fraction of the pixel's fitted albedo, > 0.
  /// Keeps noise-free data from rejecting everything over rounding differences.
  double min_scale_fraction = 0.01;
  /// robust: triples of samples tried for the consensus start of a pixel the least-squares fit
  /// does not explain (0: the rank-dropping start only), [0, 1000].
  int consensus_triples = 32;
  /// Rows per band streamed through memory, >= 1.
  int tile_rows = 64;
  /// Worker threads, 0 for OpenCV's default (all cores). `ps` and `process` decode the frames on as
  /// many (0: one a core).
  int threads = 0;
  /// Read the next band on a thread of its own while this one is solved (one more band in
  /// memory). Off: reading and solving alternate, and `read_seconds` is all of the reading.
  bool prefetch_bands = true;
  /// Near lights: use each light's position, per-pixel directions and inverse-square fall-off.
  /// Needs `intrinsics` and a depth (`near_depth` or a depth map given to RunPhotometricStereo).
  bool near_light = false;
  /// Camera of the view (near lights only; distortion honoured).
  CameraIntrinsics intrinsics;
  /// Near lights: z of the surface in the camera frame, same unit as light positions (> 0), used
  /// where no depth map is given.
  double near_depth = 0;

  Status Check() const;
  /// The fields, once (core/options.h): the `[ps]` table of `process`, bounds and help.
  template <typename Self, typename Visit>
  static void Fields(Self& self, Visit&& visit) {
    visit("method", self.method, Opt().OneOf({"l2", "robust"}).Help("l2 (Woodham) or robust (Tukey IRLS)"));
    visit("saturation_fraction", self.saturation_fraction,
          Opt().Above(0).AtMost(1).Help("a sample reaching this fraction of saturation is unusable"));
    visit("noise_floor_fraction", self.noise_floor_fraction,
          Opt().AtLeast(0).Below(1).Help("a sample below this fraction of saturation is unusable"));
    visit("min_inliers", self.min_inliers, Opt().AtLeast(3).Help("pixels with fewer inliers are masked out"));
    visit("drop_dark_fraction", self.drop_dark_fraction,
          Opt().In(0, 0.8).Help("robust: darkest samples left out of the initial fit"));
    visit("drop_bright_fraction", self.drop_bright_fraction,
          Opt().In(0, 0.8).Help("robust: brightest samples left out of the initial fit"));
    visit("irls_iterations", self.irls_iterations, Opt().In(0, 50).Help("robust: reweighting iterations"));
    visit("tukey_c", self.tukey_c, Opt().Above(0).Help("robust: Tukey's constant, residual scales"));
    visit("min_scale_fraction", self.min_scale_fraction,
          Opt().Above(0).Help("robust: lower bound of the residual scale, of the albedo"));
    visit("consensus_triples", self.consensus_triples,
          Opt().In(0, 1000).Help("robust: sample triples tried for the consensus start"));
    visit("tile_rows", self.tile_rows, Opt().AtLeast(1).Untracked().Help("rows per band streamed through memory"));
    visit("threads", self.threads,
          Opt().AtLeast(0).Untracked().Help("worker threads, also decoding the frames (0: all cores)"));
    visit("prefetch_bands", self.prefetch_bands, Opt().Untracked().Help("read the next band while this one is solved"));
    visit("near_light", self.near_light, Opt().Help("near lights: per-pixel directions and fall-off"));
    visit("intrinsics", self.intrinsics, Opt().Runtime());
    visit("near_depth", self.near_depth, Opt().Runtime());
  }
};

/// What a run produced, and how it went.
struct PsResult {
  NormalMap normals;     ///< Camera frame, unit, (0, 0, 0) where masked (docs/conventions.md).
  cv::Mat albedo;        ///< CV_32FC(channels), B, G, R like the input, 0 where masked.
  cv::Mat confidence;    ///< CV_32F: fraction of the lights that were inliers, 0 where masked.
  int64_t pixels = 0;    ///< Pixels with a normal.
  int64_t rejected = 0;  ///< Pixels inside the input mask masked for too few inliers.
  int lights = 0;
  double seconds = 0;         ///< Wall time of the run.
  double read_seconds = 0;    ///< ... of which waiting for bands from the stack (all of the reading
                              ///< when bands are not prefetched).
  int64_t robust_pixels = 0;  ///< robust: pixels the least-squares start did not explain, solved
                              ///< one at a time.
  double mean_inliers = 0;    ///< Mean inlier count over the solved pixels.
  double mean_residual = 0;   ///< Mean RMS residual of the inliers, relative to the albedo.
  bool usable = false;        ///< At least one pixel solved.
  std::string message;        ///< One line for logs and reports.
  std::string BriefReport() const;
};

/// Runs photometric stereo on a stack. `mask` (CV_8U, non-zero = object) may be empty (every
/// pixel); `depth` (CV_32F z in the camera frame) may be empty. The number of lights must match
/// the stack's.
StatusOr<PsResult> RunPhotometricStereo(ImageStack& stack, const LightSet& lights, const cv::Mat& mask,
                                        const PsOptions& options, const cv::Mat& depth = {});

/// Writes a view's outputs into `dir`: normals.exr (+ normals.json, normals_preview.png),
/// albedo.exr, albedo_preview.png (8-bit sRGB, 99th percentile to white), mask.png,
/// confidence.exr. Each atomically.
Status WritePsOutputs(const PsResult& result, const std::filesystem::path& dir);

/// Angular errors (degrees) between two normal maps over pixels valid in both.
struct AngularErrorStats {
  int64_t pixels = 0;
  double mean_deg = 0;
  double median_deg = 0;
  double p95_deg = 0;
};
AngularErrorStats CompareNormalMaps(const NormalMap& estimate, const NormalMap& truth);

}  // namespace m23
