#include "bench/ps_bench.h"

#include <unistd.h>

#include <Eigen/Dense>
#include <atomic>
#include <chrono>
#include <cmath>
#include <fstream>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <thread>

#include "core/file_util.h"
#include "core/logging.h"
#include "core/time.h"
#include "image/decode.h"
#include "image/row_decode.h"
#include "reconstruct/photometric/photometric_stereo.h"

namespace m23 {
namespace {
namespace fs = std::filesystem;

using Clock = SteadyClock;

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

Scene MakeScene(int width, int height, int channels) {
  return {width, height, channels, (width - 1) / 2.0, (height - 1) / 2.0, 0.4 * std::min(width, height)};
}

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

// Mean angular error on a 1-in-3 grid of the pixels with a normal.
double MeanErrorDeg(const Scene& scene, const NormalMap& map) {
  double sum = 0;
  int64_t count = 0;
  for (int y = 0; y < scene.height; y += 3) {
    for (int x = 0; x < scene.width; x += 3) {
      if (map.mask.at<uint8_t>(y, x) == 0) continue;
      const cv::Vec3f e = map.normals.at<cv::Vec3f>(y, x);
      const double d = std::clamp(Eigen::Vector3d(e[0], e[1], e[2]).normalized().dot(scene.Normal(x, y)), -1.0, 1.0);
      sum += std::acos(d) * 180 / M_PI;
      ++count;
    }
  }
  return count ? sum / count : -1;
}

// Runs `body` with OpenCV's thread count set to `threads` (0: leave), and restores it.
template <typename Body>
auto WithThreads(int threads, Body body) {
  const int saved = cv::getNumThreads();
  if (threads > 0) cv::setNumThreads(threads);
  auto result = body();
  cv::setNumThreads(saved);
  return result;
}

// One solver run on `stack`.
StatusOr<Json> SolverRun(ImageStack& stack, const Scene& scene, const LightSet& lights, const std::string& method,
                         int threads, int tile_rows, bool prefetch) {
  PsOptions ps;
  ps.method = method;
  ps.tile_rows = tile_rows;
  ps.threads = threads;
  ps.prefetch_bands = prefetch;
  const bool reset = ResetPeakRss();
  M23_ASSIGN_OR_RETURN(const PsResult best, RunPhotometricStereo(stack, lights, {}, ps));
  const double best_solve = best.seconds - best.read_seconds;
  const double megapixels = scene.width * static_cast<double>(scene.height) / 1e6;
  return Json{{"method", method},
              {"megapixels", megapixels},
              {"lights", lights.size()},
              {"channels", scene.channels},
              {"threads", threads > 0 ? threads : cv::getNumThreads()},
              {"seconds", best.seconds},
              {"read_seconds", best.read_seconds},
              {"solve_seconds", best_solve},
              {"mpix_lights_per_s", megapixels * lights.size() / best_solve},
              {"pixels", best.pixels},
              {"robust_pixels", best.robust_pixels},
              {"peak_rss_mb", PeakRssMb()},
              {"peak_rss_reset", reset},
              {"mean_error_deg", MeanErrorDeg(scene, best.normals)}};
}

// The reference, as numpy does it on a chunk of pixels: the 16-bit images converted to float32,
// the channels averaged, then one matrix product b = pinv(L) g for every pixel of the chunk, with
// no masking of clipped or dark samples and no normalisation; one thread.
StatusOr<Json> ReferenceRun(ImageStack& stack, const Scene& scene, const LightSet& lights, int tile_rows) {
  const int m = lights.size(), ch = scene.channels, width = scene.width;
  Eigen::MatrixXd l(m, 3);
  for (int i = 0; i < m; ++i) l.row(i) = lights.lights[i].direction.transpose();
  const Eigen::MatrixXf pinv = l.completeOrthogonalDecomposition().pseudoInverse().cast<float>();  // 3 x m
  using RowMajor = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  cv::Mat normals(scene.height, width, CV_32FC3);
  std::vector<cv::Mat> band, as_float(m);
  cv::Mat unused;
  const cv::Matx13f average(1.f / ch, 1.f / ch, 1.f / ch);
  const double best = WithThreads(1, [&] {
    const auto start = Clock::now();
    for (int y0 = 0; y0 < scene.height; y0 += tile_rows) {
      const int rows = std::min(tile_rows, scene.height - y0);
      (void)stack.ReadRows(y0, rows, &band, &unused);  // in memory: views, no copy
      const int pixels = rows * width;
      RowMajor g(m, pixels);
      for (int i = 0; i < m; ++i) {
        band[i].convertTo(as_float[i], CV_32F);  // images.astype(np.float32)
        cv::Mat row(rows, width, CV_32FC1, g.row(i).data());
        if (ch == 3) {
          cv::transform(as_float[i], row, average);  // .mean(axis=-1)
        } else {
          as_float[i].copyTo(row);
        }
      }
      const RowMajor b = pinv * g;  // pinv @ g, 3 x pixels
      for (int p = 0; p < pixels; ++p) {
        normals.at<cv::Vec3f>(y0 + p / width, p % width) = cv::Vec3f(b(0, p), b(1, p), b(2, p));
      }
    }
    return SecondsSince(start);
  });
  NormalMap map{normals, cv::Mat(scene.height, width, CV_8UC1, cv::Scalar(255))};
  const double megapixels = scene.width * static_cast<double>(scene.height) / 1e6;
  return Json{{"method",
               "numpy-like: float32 conversion, channel mean, one product with pinv(L) per band, no masking, "
               "1 thread"},
              {"megapixels", megapixels},
              {"lights", m},
              {"channels", ch},
              {"solve_seconds", best},
              {"mpix_lights_per_s", megapixels * m / best},
              {"mean_error_deg", MeanErrorDeg(scene, map)}};
}

// The files run: `lights` 16-bit PNGs of the scene written into `dir`, then, in one run, the time
// to decode them all on every core (nothing else), and the end-to-end photometric stereo from
// them: decoded by rows while solving (the top-level figures), and through the scratch file
// (`through_scratch`).
StatusOr<Json> FilesRun(const PsBenchOptions& o, const LightSet& lights, const fs::path& dir) {
  auto log = GetLogger("bench");
  const Scene scene = MakeScene(o.width, o.height, o.channels);
  M23_RETURN_IF_ERROR(EnsureDirectory(dir));
  std::vector<fs::path> files;
  {
    GeneratedStack stack(scene, lights, o.seed);
    std::vector<cv::Mat> images;
    cv::Mat unused;
    log->info("ps bench: writing {} PNG files of {}x{} into {}", lights.size(), o.width, o.height, dir.string());
    M23_RETURN_IF_ERROR(stack.ReadRows(0, scene.height, &images, &unused));  // 4.6 GB at 24 MP x 32
    for (int i = 0; i < lights.size(); ++i) {
      files.push_back(dir / ("light_" + std::to_string(i) + ".png"));
      if (!cv::imwrite(files.back().string(), images[i], {cv::IMWRITE_PNG_COMPRESSION, 1})) {
        return IoError(files.back().string() + ": cannot write");
      }
      images[i].release();
    }
  }
  const auto decode = [](const fs::path& path) -> StatusOr<LinearImage> {
    M23_ASSIGN_OR_RETURN(DecodedImage decoded, DecodeImage(path));
    return LinearImage{decoded.image, decoded.metadata.saturation_level};
  };
  const int threads = o.threads > 0 ? o.threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  // Decoding alone, every core, one image a thread at a time: whole (DecodeImage, what the
  // scratch path does), then by rows (a band at a time into one buffer a thread, what the by-rows
  // path does, without the solve). The target compares the end to end with the faster of the two.
  auto decode_all = [&](const std::function<Status(const fs::path&)>& one) -> StatusOr<double> {
    const auto start = Clock::now();
    std::atomic<size_t> next{0};
    std::vector<Status> results(files.size());
    std::vector<std::thread> workers;
    for (int t = 0; t < threads; ++t) {
      workers.emplace_back([&] {
        for (size_t f = next++; f < files.size(); f = next++) results[f] = one(files[f]);
      });
    }
    for (std::thread& worker : workers) worker.join();
    for (const Status& result : results) M23_RETURN_IF_ERROR(result);
    return SecondsSince(start);
  };
  log->info("ps bench: decoding the files alone on {} threads, whole", threads);
  M23_ASSIGN_OR_RETURN(const double decode_seconds,
                       decode_all([&](const fs::path& path) { return decode(path).status(); }));
  log->info("ps bench: decoding the files alone on {} threads, by rows", threads);
  M23_ASSIGN_OR_RETURN(const double rows_decode_seconds, decode_all([&](const fs::path& path) -> Status {
                         M23_ASSIGN_OR_RETURN(std::unique_ptr<RowImageReader> reader, OpenRowDecoder(path));
                         if (!reader) return InvalidInput(path.string() + ": does not open by rows");
                         cv::Mat band;
                         while (reader->next_row() < reader->height()) {
                           band.create(std::min(o.tile_rows, reader->height() - reader->next_row()), reader->width(),
                                       CV_16UC(reader->channels()));
                           M23_RETURN_IF_ERROR(reader->ReadNext(&band));
                         }
                         return Status::Ok();
                       }));
  const double fastest_decode = std::min(decode_seconds, rows_decode_seconds);
  // End to end, twice: the frames decoded by rows as the solve asks for them (what `ps` and
  // `process` do with PNG and TIFF), and decoded whole into the scratch file first (what they do
  // with RAW and JPEG).
  auto end_to_end = [&](bool by_rows) -> StatusOr<Json> {
    log->info("ps bench: end to end ({}, {})", o.method, by_rows ? "decoded by rows" : "through the scratch file");
    const bool reset = ResetPeakRss();
    const auto start = Clock::now();
    PsOptions ps;
    ps.method = o.method;
    ps.tile_rows = o.tile_rows;
    ps.threads = o.threads;
    M23_ASSIGN_OR_RETURN(auto stack, OpenImageFiles(files, {}, decode, dir, o.tile_rows, o.threads,
                                                    by_rows ? RowDecoderOpener() : RowReaderOpener()));
    const double open_seconds = SecondsSince(start);
    M23_ASSIGN_OR_RETURN(PsResult result, RunPhotometricStereo(*stack, lights, {}, ps));
    const double seconds = SecondsSince(start);
    const double peak = PeakRssMb();
    return Json{{"end_to_end_seconds", seconds},
                {"open_seconds", open_seconds},
                {"solve_seconds", result.seconds},
                {"solve_waiting_for_bands_seconds", result.read_seconds},
                {"end_to_end_over_decode", seconds / fastest_decode},
                {"peak_rss_mb", peak},
                {"peak_rss_reset", reset},
                {"mean_error_deg", MeanErrorDeg(scene, result.normals)}};
  };
  StatusOr<Json> rows = end_to_end(true);
  StatusOr<Json> scratch = rows.ok() ? end_to_end(false) : rows.status();
  std::error_code ignored;
  for (const fs::path& file : files) fs::remove(file, ignored);
  M23_RETURN_IF_ERROR(scratch.status());
  Json report = *rows;  // the figures of the path `ps` takes with these files
  report["files"] = files.size();
  report["format"] = "PNG, 16-bit, " + std::to_string(o.channels) + " channels, zlib level 1";
  report["megapixels"] = scene.width * static_cast<double>(scene.height) / 1e6;
  report["threads"] = threads;
  report["decode_alone_seconds"] = fastest_decode;  // what end_to_end_over_decode divides by
  report["decode_whole_alone_seconds"] = decode_seconds;
  report["decode_by_rows_alone_seconds"] = rows_decode_seconds;
  report["through_scratch"] = *scratch;
  return report;
}

Json Target(const std::string& what, double value, double bound, bool at_most) {
  return Json{
      {"target", what}, {"measured", value}, {"bound", bound}, {"met", at_most ? value <= bound : value >= bound}};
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
  if (repeats < 1) return bad("repeats", ">= 1");
  return Status::Ok();
}

StatusOr<Json> RunPhotometricBench(const PsBenchOptions& o) {
  M23_RETURN_IF_ERROR(o.Check());
  auto log = GetLogger("bench");
  const LightSet lights = BenchLights(o.lights);
  Json report;
  report["note"] =
      "images synthesised (analytic sphere on a plane, Lambertian, 16-bit, seeded noise). At the reference size "
      "they are generated into memory first and every run reads the same data; times are the fastest of "
      "`repeats`. The reference does what numpy does (float32 conversion, channel mean, one product with "
      "pinv(L), no masking) on 1 thread. Ratios: our time over the reference's (lower is faster), and 1 thread "
      "over all threads (higher is better scaling).";

  // At the reference size: the reference and both solvers on the same in-memory images.
  const Scene scene = MakeScene(o.reference_width, o.reference_height, o.channels);
  std::vector<cv::Mat> images;
  {
    GeneratedStack generator(scene, lights, o.seed);
    cv::Mat unused;
    M23_RETURN_IF_ERROR(generator.ReadRows(0, scene.height, &images, &unused));
  }
  M23_ASSIGN_OR_RETURN(auto memory, InMemoryImageStack::Create(images));
  images.clear();
  Json& at = report["at_reference_size"];
  // Rounds of every run in turn, the fastest of each counting, so that a slow spell of a shared
  // machine falls on all of them alike.
  struct Config {
    std::string method;
    int threads;
    std::string key;
  };
  std::vector<Config> configs;
  for (const std::string method : {"l2", "robust"}) {
    for (int threads : {1, o.threads})
      configs.push_back({method, threads, method + (threads == 1 ? "_1_thread" : "_all_threads")});
  }
  for (int round = 0; round < o.repeats; ++round) {
    log->info("ps bench: round {} of {} at {}x{}", round + 1, o.repeats, o.reference_width, o.reference_height);
    M23_ASSIGN_OR_RETURN(Json reference, ReferenceRun(*memory, scene, lights, o.tile_rows));
    if (round == 0 || reference["solve_seconds"].get<double>() < report["reference"]["solve_seconds"].get<double>()) {
      report["reference"] = reference;
    }
    for (const Config& c : configs) {
      M23_ASSIGN_OR_RETURN(Json run, SolverRun(*memory, scene, lights, c.method, c.threads, o.tile_rows, true));
      log->debug("ps bench: round {} {}: {:.4f} s", round + 1, c.key, run["solve_seconds"].get<double>());
      if (round == 0 || run["solve_seconds"].get<double>() < at[c.key]["solve_seconds"].get<double>()) at[c.key] = run;
    }
  }
  const double reference_seconds = report["reference"]["solve_seconds"].get<double>();
  for (const Config& c : configs) {
    report["ratios"][c.key + "_time_over_reference"] = at[c.key]["solve_seconds"].get<double>() / reference_seconds;
  }
  for (const std::string method : {"l2", "robust"}) {
    report["ratios"][method + "_1_thread_over_all_threads"] =
        at[method + "_1_thread"]["solve_seconds"].get<double>() /
        at[method + "_all_threads"]["solve_seconds"].get<double>();
  }
  memory.reset();
  Json& targets = report["targets"];
  targets.push_back(Target("l2 time over the reference (1 thread each)",
                           report["ratios"]["l2_1_thread_time_over_reference"].get<double>(), 1.0, true));
  targets.push_back(Target("robust time over the reference (1 thread each)",
                           report["ratios"]["robust_1_thread_time_over_reference"].get<double>(), 2.5, true));
  for (const std::string method : {"l2", "robust"}) {
    targets.push_back(Target(method + ": 1 thread over all threads",
                             report["ratios"][method + "_1_thread_over_all_threads"].get<double>(), 1.8, false));
  }

  if (o.full_size) {
    log->info("ps bench: {}x{} x {} lights, {} (bands generated in turn, not timed)", o.width, o.height, o.lights,
              o.method);
    const Scene full = MakeScene(o.width, o.height, o.channels);
    GeneratedStack generator(full, lights, o.seed);
    M23_ASSIGN_OR_RETURN(report["full"], SolverRun(generator, full, lights, o.method, o.threads, o.tile_rows, false));
    targets.push_back(Target("full size " + o.method + ": solve seconds", report["full"]["solve_seconds"], 8.0, true));
    targets.push_back(Target("full size " + o.method + ": peak RSS MB", report["full"]["peak_rss_mb"], 2048, true));
  }
  if (o.files) {
    const fs::path dir = (o.scratch_dir.empty() ? fs::temp_directory_path() : o.scratch_dir) /
                         ("merge23d-ps-bench-" + std::to_string(::getpid()));
    StatusOr<Json> files = FilesRun(o, lights, dir);
    std::error_code ignored;
    fs::remove_all(dir, ignored);
    M23_RETURN_IF_ERROR(files.status());
    report["files"] = *files;
    targets.push_back(Target("files: end to end over decoding alone (the faster of whole and by rows)",
                             report["files"]["end_to_end_over_decode"], 1.2, true));
  }
  return report;
}

}  // namespace m23
