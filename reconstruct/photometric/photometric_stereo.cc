#include "reconstruct/photometric/photometric_stereo.h"

#include <unistd.h>

#include <Eigen/Dense>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <fstream>
#include <numeric>
#include <opencv2/core/utility.hpp>

#include "core/file_util.h"
#include "core/logging.h"
#include "core/progress.h"

namespace m23 {
namespace fs = std::filesystem;
namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

std::string ImageShape(const cv::Mat& image) {
  return std::to_string(image.cols) + "x" + std::to_string(image.rows) + "x" + std::to_string(image.channels());
}

// The scratch file: std::fstream, unlinked right after it is opened.
Status WriteAt(std::fstream& file, const void* data, size_t size, std::streamoff offset, const std::string& what) {
  file.seekp(offset);
  file.write(static_cast<const char*>(data), static_cast<std::streamsize>(size));
  if (!file) return IoError(what + ": cannot write the photometric scratch file (disk full?)");
  return Status::Ok();
}

Status ReadAt(std::fstream& file, void* data, size_t size, std::streamoff offset) {
  file.seekg(offset);
  file.read(static_cast<char*>(data), static_cast<std::streamsize>(size));
  if (!file) return IoError("photometric scratch file: short read");
  return Status::Ok();
}

// Images decoded once into a scratch file, band-major: band b holds, for each frame (lights, then
// the ambient frame), its rows of the band contiguously. The file is unlinked as soon as it is
// open, so nothing is left behind even after a crash.
class DiskImageStack : public ImageStack {
 public:
  int width() const override { return width_; }
  int height() const override { return height_; }
  int channels() const override { return channels_; }
  int lights() const override { return lights_; }
  int saturation_level(int light) const override { return saturation_[light]; }
  bool has_ambient() const override { return has_ambient_; }

  Status ReadRows(int y0, int rows, std::vector<cv::Mat>* images, cv::Mat* ambient) override {
    if (y0 < 0 || rows <= 0 || y0 + rows > height_) return InvalidInput("photometric: rows out of range");
    images->resize(lights_);
    const int frames = lights_ + (has_ambient_ ? 1 : 0);
    for (int f = 0; f < frames; ++f) {
      cv::Mat& out = f < lights_ ? (*images)[f] : *ambient;
      out.create(rows, width_, CV_16UC(channels_));
      for (int y = y0; y < y0 + rows; ++y) {
        M23_RETURN_IF_ERROR(ReadAt(file_, out.ptr(y - y0), row_bytes_, RowOffset(f, y)));
      }
    }
    return Status::Ok();
  }

  static StatusOr<std::unique_ptr<ImageStack>> Open(const std::vector<fs::path>& files, const fs::path& ambient_file,
                                                    const ImageDecoder& decode, const fs::path& scratch_dir,
                                                    int band_rows) {
    if (files.empty()) return InvalidInput("photometric: no images");
    if (!decode) return InvalidInput("photometric: no image decoder given");
    if (band_rows < 1) return InvalidInput("photometric: band_rows must be >= 1");
    M23_RETURN_IF_ERROR(EnsureDirectory(scratch_dir));
    auto stack = std::unique_ptr<DiskImageStack>(new DiskImageStack());
    stack->lights_ = static_cast<int>(files.size());
    stack->has_ambient_ = !ambient_file.empty();
    stack->band_rows_ = band_rows;
    static std::atomic<int> counter{0};
    const fs::path scratch =
        scratch_dir / ("ps_scratch_" + std::to_string(::getpid()) + "_" + std::to_string(counter++) + ".bin");
    stack->file_.open(scratch, std::ios::in | std::ios::out | std::ios::binary | std::ios::trunc);
    if (!stack->file_) return IoError(scratch.string() + ": cannot create the scratch file");
    std::error_code ignored;
    fs::remove(scratch, ignored);  // the open stream keeps the data; nothing is left after a crash

    std::vector<fs::path> frames = files;
    if (stack->has_ambient_) frames.push_back(ambient_file);
    for (size_t f = 0; f < frames.size(); ++f) {
      const std::string name = frames[f].string();
      StatusOr<LinearImage> decoded = decode(frames[f]);
      if (!decoded.ok()) return decoded.status().WithContext(name);
      const cv::Mat& image = decoded->image;
      if (image.empty() || (image.type() != CV_16UC1 && image.type() != CV_16UC3)) {
        return InvalidInput(name + ": the decoder must give a 16-bit 1- or 3-channel image");
      }
      if (decoded->saturation_level <= 0) return InvalidInput(name + ": saturation level must be > 0");
      if (f == 0) {
        stack->width_ = image.cols;
        stack->height_ = image.rows;
        stack->channels_ = image.channels();
        stack->row_bytes_ = static_cast<size_t>(image.cols) * image.channels() * 2;
      } else if (image.cols != stack->width_ || image.rows != stack->height_ || image.channels() != stack->channels_) {
        return InvalidInput(name + ": image is " + ImageShape(image) + " but " + frames[0].string() + " is " +
                            std::to_string(stack->width_) + "x" + std::to_string(stack->height_) + "x" +
                            std::to_string(stack->channels_));
      }
      if (f < files.size()) stack->saturation_.push_back(decoded->saturation_level);
      cv::Mat continuous = image.isContinuous() ? image : image.clone();
      for (int y0 = 0; y0 < stack->height_; y0 += band_rows) {
        const int rows = std::min(band_rows, stack->height_ - y0);
        M23_RETURN_IF_ERROR(WriteAt(stack->file_, continuous.ptr(y0), rows * stack->row_bytes_,
                                    stack->RowOffset(static_cast<int>(f), y0), name));
      }
    }
    return std::unique_ptr<ImageStack>(std::move(stack));
  }

 private:
  DiskImageStack() = default;
  std::streamoff RowOffset(int frame, int y) const {
    const int frames = lights_ + (has_ambient_ ? 1 : 0);
    const int band = y / band_rows_;
    const int band_start = band * band_rows_;
    const int rows_in_band = std::min(band_rows_, height_ - band_start);
    const std::streamoff band_offset = static_cast<std::streamoff>(band_start) * frames * row_bytes_;
    return band_offset + (static_cast<std::streamoff>(frame) * rows_in_band + (y - band_start)) * row_bytes_;
  }

  int width_ = 0, height_ = 0, channels_ = 0, lights_ = 0, band_rows_ = 64;
  bool has_ambient_ = false;
  size_t row_bytes_ = 0;
  std::vector<int> saturation_;
  std::fstream file_;
};

// Per-thread buffers of one pixel's samples.
struct PixelSamples {
  std::vector<Eigen::Vector3d> l;   // unit direction toward the light
  std::vector<double> g;            // corrected value, mean over channels
  std::vector<Eigen::Vector3d> ic;  // corrected value per channel (B, G, R or channel 0)
  std::vector<double> w;            // weight of the current fit
  std::vector<int> order;           // usable sample indices
  std::vector<double> residual;

  void Resize(int m) {
    l.resize(m);
    g.resize(m);
    ic.resize(m);
    w.resize(m);
    order.reserve(m);
    residual.resize(m);
  }
};

// Weighted least squares of b in g_i = l_i . b; false when the lights are (nearly) coplanar.
bool SolveWeighted(const PixelSamples& s, Eigen::Vector3d* b) {
  Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
  Eigen::Vector3d rhs = Eigen::Vector3d::Zero();
  for (int i : s.order) {
    if (s.w[i] <= 0) continue;
    a.noalias() += s.w[i] * s.l[i] * s.l[i].transpose();
    rhs.noalias() += s.w[i] * s.g[i] * s.l[i];
  }
  const double trace = a.trace();
  if (!(trace > 0) || a.determinant() < 1e-6 * trace * trace * trace) return false;
  *b = a.ldlt().solve(rhs);
  return b->allFinite();
}

double Median(std::vector<double>* values) {
  if (values->empty()) return 0;
  auto mid = values->begin() + values->size() / 2;
  std::nth_element(values->begin(), mid, values->end());
  return *mid;
}

// Tukey IRLS from the weights in s.w (Beaton and Tukey 1974); samples the linear model predicts
// dark (l . b <= 0) cannot be fitted and get 0. Returns false when the fit degenerates; `*scale`
// receives the last residual scale.
bool Irls(const PsOptions& o, PixelSamples& s, std::vector<double>& scratch, Eigen::Vector3d* b, double* scale) {
  if (!SolveWeighted(s, b)) return false;
  *scale = o.min_scale_fraction * b->norm();
  for (int iter = 0; iter < o.irls_iterations; ++iter) {
    scratch.clear();
    for (int i : s.order) {
      s.residual[i] = s.g[i] - s.l[i].dot(*b);
      scratch.push_back(std::abs(s.residual[i]));
    }
    *scale = std::max(1.4826 * Median(&scratch), o.min_scale_fraction * b->norm());
    const double cut = o.tukey_c * *scale;
    int inliers = 0;
    for (int i : s.order) {
      const double u = s.residual[i] / cut;
      const double weight = (std::abs(u) < 1 && s.l[i].dot(*b) > 0) ? (1 - u * u) * (1 - u * u) : 0.0;
      s.w[i] = weight;
      inliers += weight > 0;
    }
    if (inliers < std::max(3, o.min_inliers)) return false;
    Eigen::Vector3d next;
    if (!SolveWeighted(s, &next)) return false;
    const double change = (next - *b).norm();
    *b = next;
    if (change < 1e-6 * b->norm()) break;
  }
  return true;
}

// Solves one pixel whose usable samples are listed in s.order (weights set to 1 for those).
// Returns the number of inliers (0 when unsolved) and b = albedo * normal.
int SolvePixel(const PsOptions& o, bool robust, PixelSamples& s, std::vector<double>& scratch, Eigen::Vector3d* b) {
  const int n = static_cast<int>(s.order.size());
  if (n < o.min_inliers) return 0;
  if (!robust) {
    if (!SolveWeighted(s, b)) return 0;
    return n;
  }
  // Start without the darkest and brightest ranks (shadows, highlights), then Tukey IRLS.
  // (Tried: a second start from every usable sample, keeping the lower Tukey cost: 2.908 vs
  // 2.911 degrees mean on the shadows+highlights test at twice the cost, so not kept.)
  std::sort(s.order.begin(), s.order.end(), [&](int a, int c) { return s.g[a] < s.g[c]; });
  int dark = static_cast<int>(std::floor(n * o.drop_dark_fraction));
  int bright = static_cast<int>(std::floor(n * o.drop_bright_fraction));
  while (n - dark - bright < std::max(3, o.min_inliers) && (dark > 0 || bright > 0)) {
    if (dark >= bright && dark > 0) {
      --dark;
    } else {
      --bright;
    }
  }
  for (int k = 0; k < n; ++k) s.w[s.order[k]] = (k >= dark && k < n - bright) ? 1.0 : 0.0;
  double scale = 0;
  if (!Irls(o, s, scratch, b, &scale)) {
    for (int i : s.order) s.w[i] = 1.0;  // the kept ranks were degenerate: start from all
    if (!Irls(o, s, scratch, b, &scale)) return 0;
  }
  int inliers = 0;
  for (int i : s.order) inliers += s.w[i] > 0;
  return inliers >= o.min_inliers ? inliers : 0;
}

}  // namespace

StatusOr<std::unique_ptr<InMemoryImageStack>> InMemoryImageStack::Create(std::vector<cv::Mat> images, cv::Mat ambient,
                                                                         int saturation_level) {
  if (images.empty()) return InvalidInput("photometric: no images");
  if (saturation_level <= 0) return InvalidInput("photometric: saturation_level must be > 0");
  const cv::Mat& first = images[0];
  for (size_t i = 0; i < images.size(); ++i) {
    const cv::Mat& image = images[i];
    if (image.type() != CV_16UC1 && image.type() != CV_16UC3) {
      return InvalidInput("photometric: image " + std::to_string(i) + " must be CV_16UC1 or CV_16UC3");
    }
    if (image.size() != first.size() || image.type() != first.type()) {
      return InvalidInput("photometric: image " + std::to_string(i) + " is " + ImageShape(image) + " but image 0 is " +
                          ImageShape(first));
    }
  }
  if (!ambient.empty() && (ambient.size() != first.size() || ambient.type() != first.type())) {
    return InvalidInput("photometric: the ambient image is " + ImageShape(ambient) + " but image 0 is " +
                        ImageShape(first));
  }
  auto stack = std::unique_ptr<InMemoryImageStack>(new InMemoryImageStack());
  stack->images_ = std::move(images);
  stack->ambient_ = std::move(ambient);
  stack->saturation_level_ = saturation_level;
  return stack;
}

Status InMemoryImageStack::ReadRows(int y0, int rows, std::vector<cv::Mat>* images, cv::Mat* ambient) {
  if (y0 < 0 || rows <= 0 || y0 + rows > height()) return InvalidInput("photometric: rows out of range");
  images->resize(images_.size());
  for (size_t i = 0; i < images_.size(); ++i) (*images)[i] = images_[i].rowRange(y0, y0 + rows);
  if (!ambient_.empty()) *ambient = ambient_.rowRange(y0, y0 + rows);
  return Status::Ok();
}

StatusOr<std::unique_ptr<ImageStack>> OpenImageFiles(const std::vector<fs::path>& files, const fs::path& ambient,
                                                     const ImageDecoder& decode, const fs::path& scratch_dir,
                                                     int band_rows) {
  return DiskImageStack::Open(files, ambient, decode, scratch_dir, band_rows);
}

Status PsOptions::Check() const {
  auto bad = [](const std::string& field, const std::string& expected) {
    return InvalidInput("photometric option '" + field + "' must be " + expected);
  };
  if (method != "l2" && method != "robust") return bad("method", "'l2' or 'robust', got '" + method + "'");
  if (!(saturation_fraction > 0 && saturation_fraction <= 1)) return bad("saturation_fraction", "in (0, 1]");
  if (!(noise_floor_fraction >= 0 && noise_floor_fraction < 1)) return bad("noise_floor_fraction", "in [0, 1)");
  if (min_inliers < 3) return bad("min_inliers", ">= 3");
  if (!(drop_dark_fraction >= 0 && drop_dark_fraction <= 0.8)) return bad("drop_dark_fraction", "in [0, 0.8]");
  if (!(drop_bright_fraction >= 0 && drop_bright_fraction <= 0.8)) return bad("drop_bright_fraction", "in [0, 0.8]");
  if (irls_iterations < 0 || irls_iterations > 50) return bad("irls_iterations", "in [0, 50]");
  if (!(tukey_c > 0) || !std::isfinite(tukey_c)) return bad("tukey_c", "> 0");
  if (!(min_scale_fraction > 0) || !std::isfinite(min_scale_fraction)) return bad("min_scale_fraction", "> 0");
  if (tile_rows < 1) return bad("tile_rows", ">= 1");
  if (threads < 0) return bad("threads", ">= 0");
  if (near_light) {
    Status s = intrinsics.Check();
    if (!s.ok()) return s.WithContext("photometric option 'intrinsics' (needed by near_light)");
    if (!(near_depth >= 0) || !std::isfinite(near_depth)) return bad("near_depth", ">= 0 (0: depth map only)");
  }
  return Status::Ok();
}

std::string PsResult::BriefReport() const {
  return fmt::format(
      "photometric stereo: {} pixels solved, {} rejected, {} lights, {:.2f} inliers on average, "
      "{:.2f} s ({:.2f} s reading){}",
      pixels, rejected, lights, mean_inliers, seconds, read_seconds, usable ? "" : " - NOT USABLE");
}

StatusOr<PsResult> RunPhotometricStereo(ImageStack& stack, const LightSet& lights, const cv::Mat& mask,
                                        const PsOptions& options, const cv::Mat& depth) {
  M23_RETURN_IF_ERROR(options.Check());
  const auto start = Clock::now();
  const int width = stack.width(), height = stack.height(), channels = stack.channels(), m = stack.lights();
  if (lights.size() != m) {
    return InvalidInput(lights.source + ": " + std::to_string(lights.size()) + " lights for " + std::to_string(m) +
                        " images");
  }
  if (!mask.empty() && (mask.size() != cv::Size(width, height) || mask.type() != CV_8UC1)) {
    return InvalidInput("photometric: the mask must be an 8-bit " + std::to_string(width) + "x" +
                        std::to_string(height) + " image, got " + ImageShape(mask));
  }
  if (options.near_light) {
    if (!lights.HasPositions()) return InvalidInput(lights.source + ": near_light needs a position for every light");
    if (options.intrinsics.width != width || options.intrinsics.height != height) {
      return InvalidInput("photometric option 'intrinsics': size differs from the images'");
    }
    if (!depth.empty() && (depth.size() != cv::Size(width, height) || depth.type() != CV_32FC1)) {
      return InvalidInput("photometric: the depth map must be CV_32F of the images' size");
    }
    if (depth.empty() && !(options.near_depth > 0)) {
      return InvalidInput("photometric option 'near_depth' must be > 0 when no depth map is given");
    }
  }
  const bool robust = options.method == "robust";
  // Per light and channel (B, G, R order of the stack), the factor dividing out the intensity.
  std::vector<Eigen::Vector3d> inv_intensity(m);
  std::vector<double> saturation(m), floor(m);
  for (int i = 0; i < m; ++i) {
    const Eigen::Vector3d& rgb = lights.lights[i].intensity_rgb;
    inv_intensity[i] =
        channels == 3 ? Eigen::Vector3d(1 / rgb[2], 1 / rgb[1], 1 / rgb[0]) : Eigen::Vector3d::Constant(3 / rgb.sum());
    saturation[i] = options.saturation_fraction * stack.saturation_level(i);
    floor[i] = options.noise_floor_fraction * stack.saturation_level(i);
  }

  PsResult result;
  result.lights = m;
  result.normals.normals = cv::Mat(height, width, CV_32FC3, cv::Scalar::all(0));
  result.normals.mask = cv::Mat(height, width, CV_8UC1, cv::Scalar(0));
  result.albedo = cv::Mat(height, width, CV_32FC(channels), cv::Scalar::all(0));
  result.confidence = cv::Mat(height, width, CV_32FC1, cv::Scalar(0));
  std::vector<int64_t> row_pixels(height, 0), row_rejected(height, 0);
  std::vector<double> row_inliers(height, 0), row_residual(height, 0);

  const int saved_threads = cv::getNumThreads();
  if (options.threads > 0) cv::setNumThreads(options.threads);
  std::vector<cv::Mat> band;
  cv::Mat ambient;
  Status status;
  Progress progress("photometric stereo", height);
  for (int y0 = 0; y0 < height && status.ok(); y0 += options.tile_rows) {
    const int rows = std::min(options.tile_rows, height - y0);
    const auto read_start = Clock::now();
    status = stack.ReadRows(y0, rows, &band, &ambient);
    result.read_seconds += SecondsSince(read_start);
    if (!status.ok()) break;
    const bool has_ambient = stack.has_ambient();
    cv::parallel_for_(cv::Range(0, rows), [&](const cv::Range& range) {
      PixelSamples s;
      s.Resize(m);
      std::vector<double> scratch;
      scratch.reserve(m);
      for (int r = range.start; r < range.end; ++r) {
        const int y = y0 + r;
        const uint8_t* mask_row = mask.empty() ? nullptr : mask.ptr<uint8_t>(y);
        for (int x = 0; x < width; ++x) {
          if (mask_row && mask_row[x] == 0) continue;
          Eigen::Vector3d point = Eigen::Vector3d::Zero();
          if (options.near_light) {
            const double z = depth.empty() ? options.near_depth : depth.at<float>(y, x);
            const Eigen::Vector3d ray = options.intrinsics.HasDistortion()
                                            ? options.intrinsics.Unproject(Eigen::Vector2d(x, y))
                                            : Eigen::Vector3d((x - options.intrinsics.cx) / options.intrinsics.fx,
                                                              (y - options.intrinsics.cy) / options.intrinsics.fy, 1.0);
            point = ray * z;
          }
          s.order.clear();
          for (int i = 0; i < m; ++i) {
            const uint16_t* v = band[i].ptr<uint16_t>(r) + x * channels;
            const uint16_t* a = has_ambient ? ambient.ptr<uint16_t>(r) + x * channels : nullptr;
            bool clipped = false;
            double raw_sum = 0;
            Eigen::Vector3d corrected = Eigen::Vector3d::Zero();
            double falloff = 1.0;
            if (options.near_light) {
              const Eigen::Vector3d to_light = *lights.lights[i].position - point;
              const double d2 = to_light.squaredNorm();
              s.l[i] = to_light / std::sqrt(d2);
              falloff = d2;
            } else {
              s.l[i] = lights.lights[i].direction;
            }
            for (int c = 0; c < channels; ++c) {
              clipped |= v[c] >= saturation[i];
              const double value = static_cast<double>(v[c]) - (a ? a[c] : 0);
              raw_sum += value;
              corrected[c] = value * inv_intensity[i][c] * falloff;
            }
            if (clipped || raw_sum < floor[i] * channels) continue;
            s.ic[i] = corrected;
            s.g[i] = corrected.head(channels).sum() / channels;
            s.w[i] = 1.0;
            s.order.push_back(i);
          }
          Eigen::Vector3d b;
          const int inliers = SolvePixel(options, robust, s, scratch, &b);
          const double rho = inliers > 0 ? b.norm() : 0;
          if (inliers == 0 || !(rho > 0)) {
            ++row_rejected[y];
            continue;
          }
          const Eigen::Vector3d n = b / rho;
          // Albedo per channel along the joint normal, over the same inliers and weights.
          Eigen::Vector3d num = Eigen::Vector3d::Zero();
          double den = 0, residual2 = 0, weight_sum = 0;
          for (int i : s.order) {
            if (s.w[i] <= 0) continue;
            const double shade = s.l[i].dot(n);
            num += s.w[i] * shade * s.ic[i];
            den += s.w[i] * shade * shade;
            const double res = s.g[i] - rho * shade;
            residual2 += s.w[i] * res * res;
            weight_sum += s.w[i];
          }
          if (!(den > 0)) {
            ++row_rejected[y];
            continue;
          }
          result.normals.normals.at<cv::Vec3f>(y, x) = cv::Vec3f(n.x(), n.y(), n.z());
          result.normals.mask.at<uint8_t>(y, x) = 255;
          float* albedo = result.albedo.ptr<float>(y) + x * channels;
          for (int c = 0; c < channels; ++c) albedo[c] = static_cast<float>(num[c] / den);
          result.confidence.at<float>(y, x) = static_cast<float>(inliers) / m;
          ++row_pixels[y];
          row_inliers[y] += inliers;
          row_residual[y] += std::sqrt(residual2 / weight_sum) / rho;
        }
      }
    });
    progress.Update(y0 + rows);
  }
  progress.Finish();
  if (options.threads > 0) cv::setNumThreads(saved_threads);
  M23_RETURN_IF_ERROR(status);

  double inliers = 0, residual = 0;
  for (int y = 0; y < height; ++y) {
    result.pixels += row_pixels[y];
    result.rejected += row_rejected[y];
    inliers += row_inliers[y];
    residual += row_residual[y];
  }
  if (result.pixels > 0) {
    result.mean_inliers = inliers / result.pixels;
    result.mean_residual = residual / result.pixels;
  }
  result.usable = result.pixels > 0;
  result.seconds = SecondsSince(start);
  result.message = result.BriefReport();
  GetLogger("reconstruct")->info("{}", result.message);
  return result;
}

namespace {

// The forward sRGB curve (IEC 61966-2-1), linear [0, 1] to encoded [0, 1], for previews.
double LinearToSrgb(double v) {
  v = std::clamp(v, 0.0, 1.0);
  return v <= 0.0031308 ? 12.92 * v : 1.055 * std::pow(v, 1 / 2.4) - 0.055;
}

cv::Mat AlbedoPreview(const cv::Mat& albedo, const cv::Mat& mask) {
  std::vector<float> values;
  for (int y = 0; y < albedo.rows; ++y) {
    const float* row = albedo.ptr<float>(y);
    for (int x = 0; x < albedo.cols; ++x) {
      if (mask.at<uint8_t>(y, x) == 0) continue;
      for (int c = 0; c < albedo.channels(); ++c) values.push_back(row[x * albedo.channels() + c]);
    }
  }
  double white = 1.0;
  if (!values.empty()) {
    auto p99 = values.begin() + static_cast<ptrdiff_t>(0.99 * (values.size() - 1));
    std::nth_element(values.begin(), p99, values.end());
    if (*p99 > 0) white = *p99;
  }
  std::vector<uint8_t> lut(4096);
  for (int k = 0; k < 4096; ++k) lut[k] = static_cast<uint8_t>(std::lround(255 * LinearToSrgb(k / 4095.0)));
  cv::Mat preview(albedo.size(), CV_8UC(albedo.channels()));
  for (int y = 0; y < albedo.rows; ++y) {
    const float* in = albedo.ptr<float>(y);
    uint8_t* out = preview.ptr<uint8_t>(y);
    for (int k = 0; k < albedo.cols * albedo.channels(); ++k) {
      const double v = std::clamp(in[k] / white, 0.0, 1.0);
      out[k] = lut[static_cast<int>(std::lround(v * 4095))];
    }
  }
  return preview;
}

}  // namespace

Status WritePsOutputs(const PsResult& result, const fs::path& dir) {
  M23_RETURN_IF_ERROR(EnsureDirectory(dir));
  M23_RETURN_IF_ERROR(WriteNormalMap(dir / "normals.exr", result.normals));
  M23_RETURN_IF_ERROR(WriteFloatImage(dir / "albedo.exr", result.albedo));
  M23_RETURN_IF_ERROR(WriteImage(dir / "albedo_preview.png", AlbedoPreview(result.albedo, result.normals.mask)));
  M23_RETURN_IF_ERROR(WriteFloatImage(dir / "confidence.exr", result.confidence));
  return WriteMask(dir / "mask.png", result.normals.mask);
}

AngularErrorStats CompareNormalMaps(const NormalMap& estimate, const NormalMap& truth) {
  AngularErrorStats stats;
  if (estimate.normals.size() != truth.normals.size()) return stats;
  std::vector<double> errors;
  for (int y = 0; y < truth.normals.rows; ++y) {
    for (int x = 0; x < truth.normals.cols; ++x) {
      if (estimate.mask.at<uint8_t>(y, x) == 0 || truth.mask.at<uint8_t>(y, x) == 0) continue;
      const cv::Vec3f a = estimate.normals.at<cv::Vec3f>(y, x), b = truth.normals.at<cv::Vec3f>(y, x);
      const double na = cv::norm(a), nb = cv::norm(b);
      if (!(na > 0) || !(nb > 0)) continue;
      const double cosine = std::clamp(static_cast<double>(a.dot(b)) / (na * nb), -1.0, 1.0);
      errors.push_back(std::acos(cosine) * 180.0 / M_PI);
    }
  }
  stats.pixels = static_cast<int64_t>(errors.size());
  if (errors.empty()) return stats;
  stats.mean_deg = std::accumulate(errors.begin(), errors.end(), 0.0) / errors.size();
  auto at = [&](double q) {
    auto it = errors.begin() + static_cast<ptrdiff_t>(q * (errors.size() - 1));
    std::nth_element(errors.begin(), it, errors.end());
    return *it;
  };
  stats.median_deg = at(0.5);
  stats.p95_deg = at(0.95);
  return stats;
}

}  // namespace m23
