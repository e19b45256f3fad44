#include "reconstruct/photometric/ps_bench.h"

#include <Eigen/Dense>
#include <chrono>
#include <cmath>
#include <fstream>
#include <opencv2/core/utility.hpp>
#include <thread>

#include "core/logging.h"
#include "reconstruct/photometric/photometric_stereo.h"

namespace m23 {
namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

uint64_t SplitMix(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

// Peak resident memory since the last reset, MB (VmHWM of /proc/self/status).
double PeakRssMb() {
  std::ifstream in("/proc/self/status");
  std::string key;
  while (in >> key) {
    if (key == "VmHWM:") {
      double kb = 0;
      in >> kb;
      return kb / 1024.0;
    }
    std::getline(in, key);
  }
  return -1;
}

// Resets VmHWM to the current RSS (Linux >= 4.0); false when not permitted.
bool ResetPeakRss() {
  std::ofstream out("/proc/self/clear_refs");
  out << "5";
  out.flush();
  return static_cast<bool>(out);
}

// The analytic scene: a sphere filling 80% of the short side on a plane tilted away.
struct Scene {
  int width, height, channels;
  double cx, cy, radius;
  Eigen::Vector3d plane_normal = Eigen::Vector3d(0.15, -0.25, -1).normalized();

  Eigen::Vector3d Normal(int x, int y) const {
    const double u = (x - cx) / radius, v = (y - cy) / radius, r2 = u * u + v * v;
    if (r2 < 1) return {u, v, -std::sqrt(1 - r2)};
    return plane_normal;
  }
  double Albedo(int x, int y, int c) const {
    return 0.55 + 0.3 * std::sin(x / 97.0 + 2.1 * c) * std::cos(y / 53.0 + c);
  }
};

LightSet BenchLights(int count) {
  LightSet set;
  set.source = "bench lights";
  for (int i = 0; i < count; ++i) {
    const double elevation = (20.0 + 40.0 * (i % 4) / 3.0) * M_PI / 180;  // from the view axis
    const double azimuth = 2 * M_PI * i / count + 0.3 * (i % 4);
    Light light;
    light.direction = Eigen::Vector3d(std::sin(elevation) * std::cos(azimuth), std::sin(elevation) * std::sin(azimuth),
                                      -std::cos(elevation));
    set.lights.push_back(light);
  }
  return set;
}

// Synthesises every light's rows on demand, so the full-size run needs no 4.6 GB of input.
class GeneratedStack : public ImageStack {
 public:
  GeneratedStack(Scene scene, const LightSet& lights, uint64_t seed) : scene_(scene), lights_(lights), seed_(seed) {}
  int width() const override { return scene_.width; }
  int height() const override { return scene_.height; }
  int channels() const override { return scene_.channels; }
  int lights() const override { return lights_.size(); }
  int saturation_level(int) const override { return 65535; }
  bool has_ambient() const override { return false; }
  Status ReadRows(int y0, int rows, std::vector<cv::Mat>* images, cv::Mat*) override {
    images->resize(lights_.size());
    for (auto& image : *images) image.create(rows, scene_.width, CV_16UC(scene_.channels));
    cv::parallel_for_(cv::Range(0, rows), [&](const cv::Range& range) {
      for (int r = range.start; r < range.end; ++r) Row(y0 + r, r, images);
    });
    return Status::Ok();
  }
  // Row y of every image into row r of `images`.
  void Row(int y, int r, std::vector<cv::Mat>* images) const {
    const int ch = scene_.channels;
    for (int x = 0; x < scene_.width; ++x) {
      const Eigen::Vector3d n = scene_.Normal(x, y);
      double albedo[3];
      for (int c = 0; c < ch; ++c) albedo[c] = scene_.Albedo(x, y, c);
      for (int i = 0; i < lights_.size(); ++i) {
        const double shade = std::max(0.0, lights_.lights[i].direction.dot(n));
        uint16_t* out = (*images)[i].ptr<uint16_t>(r) + x * ch;
        uint64_t h = SplitMix(seed_ ^ (static_cast<uint64_t>(y) << 40) ^ (static_cast<uint64_t>(x) << 8) ^ i);
        for (int c = 0; c < ch; ++c) {
          h = SplitMix(h);
          const double noise = 40.0 * (((h & 0xFFFF) + ((h >> 16) & 0xFFFF)) / 65535.0 - 1.0);
          const double v = 60000.0 * albedo[c] * shade + noise;
          out[c] = static_cast<uint16_t>(std::clamp(std::lround(v), 0L, 65535L));
        }
      }
    }
  }

 private:
  Scene scene_;
  const LightSet& lights_;
  uint64_t seed_;
};

double MeanErrorDeg(const Scene& scene, const NormalMap& map) {
  double sum = 0;
  int64_t count = 0;
  for (int y = 0; y < scene.height; y += 3) {
    for (int x = 0; x < scene.width; x += 3) {
      if (map.mask.at<uint8_t>(y, x) == 0) continue;
      const cv::Vec3f e = map.normals.at<cv::Vec3f>(y, x);
      const double d = std::clamp(Eigen::Vector3d(e[0], e[1], e[2]).dot(scene.Normal(x, y)), -1.0, 1.0);
      sum += std::acos(d) * 180 / M_PI;
      ++count;
    }
  }
  return count ? sum / count : -1;
}

Scene MakeScene(int width, int height, int channels) {
  return {width, height, channels, (width - 1) / 2.0, (height - 1) / 2.0, 0.4 * std::min(width, height)};
}

StatusOr<Json> StreamedRun(const PsBenchOptions& o, int width, int height, const std::string& method, int threads,
                           const LightSet& lights) {
  const Scene scene = MakeScene(width, height, o.channels);
  GeneratedStack stack(scene, lights, o.seed);
  PsOptions ps;
  ps.method = method;
  ps.tile_rows = o.tile_rows;
  ps.threads = threads;
  const bool reset = ResetPeakRss();
  const double rss_before = PeakRssMb();
  M23_ASSIGN_OR_RETURN(PsResult result, RunPhotometricStereo(stack, lights, {}, ps));
  const double megapixels = width * static_cast<double>(height) / 1e6;
  const double solve = result.seconds - result.read_seconds;
  return Json{{"method", method},
              {"megapixels", megapixels},
              {"lights", lights.size()},
              {"channels", o.channels},
              {"threads", threads > 0 ? threads : cv::getNumThreads()},
              {"seconds", result.seconds},
              {"generate_seconds", result.read_seconds},
              {"solve_seconds", solve},
              {"mpix_lights_per_s", megapixels * lights.size() / solve},
              {"mpix_lights_per_s_with_generation", megapixels * lights.size() / result.seconds},
              {"pixels", result.pixels},
              {"peak_rss_mb", PeakRssMb()},
              {"rss_at_start_mb", rss_before},
              {"peak_rss_reset", reset},
              {"mean_error_deg", MeanErrorDeg(scene, result.normals)}};
}

// The straightforward reference: every image converted to float and held in memory, then per
// pixel an Eigen least-squares solve (QR) over the usable samples, one thread.
StatusOr<Json> ReferenceRun(const PsBenchOptions& o, const LightSet& lights) {
  const Scene scene = MakeScene(o.reference_width, o.reference_height, o.channels);
  const bool reset = ResetPeakRss();
  const auto start = Clock::now();
  std::vector<cv::Mat> images16;
  {
    GeneratedStack stack(scene, lights, o.seed);
    cv::Mat unused;
    M23_RETURN_IF_ERROR(stack.ReadRows(0, scene.height, &images16, &unused));
  }
  const double generate = SecondsSince(start);
  const auto solve_start = Clock::now();
  std::vector<cv::Mat> images(images16.size());
  for (size_t i = 0; i < images16.size(); ++i) images16[i].convertTo(images[i], CV_32F);
  images16.clear();
  const int m = lights.size(), ch = o.channels;
  NormalMap map{cv::Mat(scene.height, scene.width, CV_32FC3, cv::Scalar::all(0)),
                cv::Mat(scene.height, scene.width, CV_8UC1, cv::Scalar(0))};
  const double saturation = 0.98 * 65535, floor = 0.002 * 65535;
  for (int y = 0; y < scene.height; ++y) {
    for (int x = 0; x < scene.width; ++x) {
      Eigen::MatrixXd a(m, 3);
      Eigen::VectorXd g(m);
      int k = 0;
      for (int i = 0; i < m; ++i) {
        const float* v = images[i].ptr<float>(y) + x * ch;
        double sum = 0;
        bool clipped = false;
        for (int c = 0; c < ch; ++c) {
          sum += v[c];
          clipped |= v[c] >= saturation;
        }
        if (clipped || sum < floor * ch) continue;
        a.row(k) = lights.lights[i].direction.transpose();
        g[k] = sum / ch;
        ++k;
      }
      if (k < 3) continue;
      const Eigen::Vector3d b = a.topRows(k).colPivHouseholderQr().solve(g.head(k));
      if (!(b.norm() > 0)) continue;
      const Eigen::Vector3d n = b.normalized();
      map.normals.at<cv::Vec3f>(y, x) = cv::Vec3f(n.x(), n.y(), n.z());
      map.mask.at<uint8_t>(y, x) = 255;
    }
  }
  const double solve = SecondsSince(solve_start);
  const double megapixels = scene.width * static_cast<double>(scene.height) / 1e6;
  return Json{{"method", "per-pixel QR least squares, whole float images in memory, 1 thread"},
              {"megapixels", megapixels},
              {"lights", m},
              {"channels", ch},
              {"seconds", generate + solve},
              {"generate_seconds", generate},
              {"solve_seconds", solve},
              {"mpix_lights_per_s", megapixels * m / solve},
              {"peak_rss_mb", PeakRssMb()},
              {"peak_rss_reset", reset},
              {"input_bytes_at_full_size_gb", static_cast<double>(o.width) * o.height * m * ch * sizeof(float) / 1e9},
              {"mean_error_deg", MeanErrorDeg(scene, map)}};
}

}  // namespace

Status PsBenchOptions::Check() const {
  auto bad = [](const std::string& field, const std::string& expected) {
    return InvalidInput("ps bench option '" + field + "' must be " + expected);
  };
  if (width <= 0 || height <= 0) return bad(width <= 0 ? "width" : "height", "> 0");
  if (reference_width <= 0 || reference_height <= 0) {
    return bad(reference_width <= 0 ? "reference_width" : "reference_height", "> 0");
  }
  if (lights < 3) return bad("lights", ">= 3");
  if (channels != 1 && channels != 3) return bad("channels", "1 or 3");
  if (method != "l2" && method != "robust") return bad("method", "'l2' or 'robust'");
  if (tile_rows < 1) return bad("tile_rows", ">= 1");
  if (threads < 0) return bad("threads", ">= 0");
  return Status::Ok();
}

StatusOr<Json> RunPhotometricBench(const PsBenchOptions& o) {
  M23_RETURN_IF_ERROR(o.Check());
  auto log = GetLogger("reconstruct");
  const LightSet lights = BenchLights(o.lights);
  Json report;
  report["note"] =
      "images synthesised band by band (analytic sphere on a plane, Lambertian, 16-bit, seeded noise); "
      "solve_seconds excludes the generator, no decoding or disk reads are timed. The reference holds every "
      "image as float in memory and runs per-pixel QR on one thread, at the reference size.";
  if (o.full_size) {
    log->info("ps bench: {}x{} x {} lights, {}", o.width, o.height, o.lights, o.method);
    M23_ASSIGN_OR_RETURN(report["full"], StreamedRun(o, o.width, o.height, o.method, o.threads, lights));
  }
  log->info("ps bench: reference at {}x{}", o.reference_width, o.reference_height);
  M23_ASSIGN_OR_RETURN(Json reference, ReferenceRun(o, lights));
  report["reference"] = reference;
  Json at_reference;
  for (const std::string method : {"l2", "robust"}) {
    for (int threads : {1, o.threads}) {
      M23_ASSIGN_OR_RETURN(Json run, StreamedRun(o, o.reference_width, o.reference_height, method, threads, lights));
      const std::string key = method + (threads == 1 ? "_1_thread" : "_all_threads");
      at_reference[key] = run;
      report["ratios"][key + "_over_reference"] =
          run["mpix_lights_per_s"].get<double>() / reference["mpix_lights_per_s"].get<double>();
    }
  }
  report["streamed_at_reference_size"] = at_reference;
  if (o.full_size) {
    report["ratios"]["full_over_reference"] =
        report["full"]["mpix_lights_per_s"].get<double>() / reference["mpix_lights_per_s"].get<double>();
    report["full_under_2gb"] = report["full"]["peak_rss_mb"].get<double>() < 2048;
  }
  return report;
}

}  // namespace m23
