#include "reconstruct/photometric/photometric_stereo.h"

#include <fcntl.h>
#include <unistd.h>

#include <Eigen/Dense>
#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstring>
#include <functional>
#include <mutex>
#include <new>
#include <numeric>
#include <opencv2/core/utility.hpp>
#include <thread>

#include "core/file_util.h"
#include "core/large_mat.h"
#include "core/logging.h"
#include "core/progress.h"
#include "core/time.h"
#include "reconstruct/photometric/internal/ps_block.h"

namespace m23 {
namespace fs = std::filesystem;
namespace {

using Clock = SteadyClock;

std::string ImageShape(const cv::Mat& image) {
  return std::to_string(image.cols) + "x" + std::to_string(image.rows) + "x" + std::to_string(image.channels());
}

// `f()`, with an exception (out of memory in a decoder thread) as a failed status instead of the
// end of the process.
template <class F>
Status CatchingExceptions(F&& f) {
  try {
    return f();
  } catch (const std::bad_alloc&) {
    return Failed("photometric: out of memory decoding the frames");
  } catch (const std::exception& e) {
    return Failed(std::string("photometric: decoding the frames: ") + e.what());
  }
}

// `one(i)` for i in [0, count) on `threads` threads (this one among them), each taking the next
// index; after a failure no more are handed out. Each index's status (Ok where not run).
std::vector<Status> EachOnThreads(int count, int threads, const std::function<Status(int)>& one) {
  std::vector<Status> results(count);
  std::atomic<int> next{0};
  auto work = [&] {
    for (int i = next++; i < count; i = next++) {
      results[i] = CatchingExceptions([&] { return one(i); });
      if (!results[i].ok()) next = count;
    }
  };
  std::vector<std::thread> workers;
  for (int t = 1; t < std::min(threads, count); ++t) workers.emplace_back(work);
  work();
  for (std::thread& worker : workers) worker.join();
  return results;
}

// A frame of another shape than the list's first: both named.
Status ShapeMismatch(const fs::path& frame, const cv::Vec3i& shape, const fs::path& first,
                     const cv::Vec3i& first_shape) {
  auto text = [](const cv::Vec3i& v) {
    return std::to_string(v[0]) + "x" + std::to_string(v[1]) + "x" + std::to_string(v[2]);
  };
  return InvalidInput(frame.string() + ": image is " + text(shape) + " but " + first.string() + " is " +
                      text(first_shape));
}

// The scratch file: a descriptor for positional reads and writes from several threads,
// unlinked right after it is created.
class ScratchFile {
 public:
  ScratchFile() = default;
  ScratchFile(const ScratchFile&) = delete;
  ScratchFile& operator=(const ScratchFile&) = delete;
  ~ScratchFile() {
    if (fd_ >= 0) ::close(fd_);
  }

  Status Create(const fs::path& path) {
    fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_EXCL | O_CLOEXEC, 0600);
    if (fd_ < 0) return IoError(path.string() + ": cannot create the scratch file: " + std::strerror(errno));
    dir_ = path.parent_path().string();
    ::unlink(path.c_str());  // the descriptor keeps the data; nothing is left after a crash
    return Status::Ok();
  }

  Status WriteAt(const void* data, size_t size, off_t offset, const std::string& what) const {
    const char* bytes = static_cast<const char*>(data);
    while (size > 0) {
      const ssize_t n = ::pwrite(fd_, bytes, size, offset);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) {
        // The folder is what a user can free or change; `what` is the frame being decoded.
        return IoError(dir_ + ": cannot write the photometric scratch file (decoding " + what +
                       "): " + (n < 0 ? std::strerror(errno) : "no space written (disk full?)"));
      }
      bytes += n;
      size -= static_cast<size_t>(n);
      offset += n;
    }
    return Status::Ok();
  }

  Status ReadAt(void* data, size_t size, off_t offset) const {
    char* bytes = static_cast<char*>(data);
    while (size > 0) {
      const ssize_t n = ::pread(fd_, bytes, size, offset);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) return IoError("photometric scratch file: short read");
      bytes += n;
      size -= static_cast<size_t>(n);
      offset += n;
    }
    return Status::Ok();
  }

 private:
  int fd_ = -1;
  std::string dir_;  // where it was created
};

// Images decoded once into a scratch file, band-major: band b holds, for each frame (lights, then
// the ambient frame), its rows of the band contiguously, so a band of every frame is one read.
// Frames are decoded on several threads at once, each writing its own bands.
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
      // Rows of one band are contiguous in the file and in `out`: one read per band touched.
      for (int y = y0; y < y0 + rows;) {
        const int band_end = std::min((y / band_rows_ + 1) * band_rows_, height_);
        const int run = std::min(band_end, y0 + rows) - y;
        M23_RETURN_IF_ERROR(file_.ReadAt(out.ptr(y - y0), run * row_bytes_, RowOffset(f, y)));
        y += run;
      }
    }
    return Status::Ok();
  }

  // `frames`: the lights' files, then the ambient frame's when `has_ambient`. `threads` >= 1.
  static StatusOr<std::unique_ptr<ImageStack>> Open(const std::vector<fs::path>& frames, bool has_ambient,
                                                    const ImageDecoder& decode, const fs::path& scratch_dir,
                                                    int band_rows, int threads) {
    if (!decode) return InvalidInput("photometric: no image decoder given");
    if (band_rows < 1) return InvalidInput("photometric: band_rows must be >= 1");
    M23_RETURN_IF_ERROR(EnsureDirectory(scratch_dir));
    auto stack = std::unique_ptr<DiskImageStack>(new DiskImageStack());
    stack->lights_ = static_cast<int>(frames.size()) - (has_ambient ? 1 : 0);
    stack->has_ambient_ = has_ambient;
    stack->band_rows_ = band_rows;
    static std::atomic<int> counter{0};
    M23_RETURN_IF_ERROR(stack->file_.Create(
        scratch_dir / ("ps_scratch_" + std::to_string(::getpid()) + "_" + std::to_string(counter++) + ".bin")));
    stack->saturation_.assign(stack->lights_, 0);
    // Every frame on `threads` threads, each holding one decoded image at a time. The first frame
    // decoded sets the layout; a frame of another shape is not written, and the error names the
    // first bad file of the list against the list's first file, whatever the timing.
    std::vector<cv::Vec3i> shapes(frames.size(), cv::Vec3i(-1, -1, -1));
    const std::vector<Status> results = EachOnThreads(static_cast<int>(frames.size()), threads, [&](int f) {
      return stack->AddFrame(f, frames[f], decode, &shapes[f]);
    });
    for (size_t f = 0; f < frames.size(); ++f) {
      if (!results[f].ok()) return results[f];
      const cv::Vec3i& shape = shapes[f];
      if (shape[0] < 0) continue;  // not reached after a failure
      if (shape != shapes[0]) return ShapeMismatch(frames[f], shape, frames[0], shapes[0]);
    }
    return std::unique_ptr<ImageStack>(std::move(stack));
  }

 private:
  DiskImageStack() = default;
  off_t RowOffset(int frame, int y) const {
    const int frames = lights_ + (has_ambient_ ? 1 : 0);
    const int band = y / band_rows_;
    const int band_start = band * band_rows_;
    const int rows_in_band = std::min(band_rows_, height_ - band_start);
    const off_t band_offset = static_cast<off_t>(band_start) * frames * row_bytes_;
    return band_offset + (static_cast<off_t>(frame) * rows_in_band + (y - band_start)) * row_bytes_;
  }

  // Decodes frame `f` into `*shape` (width, height, channels) and, when it has the layout's shape
  // (set by the first frame decoded), writes its bands. A frame of another shape is left for Open
  // to report.
  Status AddFrame(int f, const fs::path& path, const ImageDecoder& decode, cv::Vec3i* shape) {
    const std::string name = path.string();
    StatusOr<LinearImage> decoded = decode(path);
    if (!decoded.ok()) return decoded.status().WithContext(name);
    const cv::Mat& image = decoded->image;
    if (image.empty() || (image.type() != CV_16UC1 && image.type() != CV_16UC3)) {
      return InvalidInput(name + ": the decoder must give a 16-bit 1- or 3-channel image");
    }
    if (decoded->saturation_level <= 0) return InvalidInput(name + ": saturation level must be > 0");
    *shape = cv::Vec3i(image.cols, image.rows, image.channels());
    {
      std::lock_guard<std::mutex> lock(layout_mutex_);
      if (row_bytes_ == 0) {
        width_ = image.cols;
        height_ = image.rows;
        channels_ = image.channels();
        row_bytes_ = static_cast<size_t>(image.cols) * image.channels() * 2;
      } else if (image.cols != width_ || image.rows != height_ || image.channels() != channels_) {
        return Status::Ok();  // reported by Open against the list's first file
      }
    }
    if (f < lights_) saturation_[f] = decoded->saturation_level;
    const cv::Mat continuous = image.isContinuous() ? image : image.clone();
    for (int y0 = 0; y0 < height_; y0 += band_rows_) {
      const int rows = std::min(band_rows_, height_ - y0);
      M23_RETURN_IF_ERROR(file_.WriteAt(continuous.ptr(y0), rows * row_bytes_, RowOffset(f, y0), name));
    }
    return Status::Ok();
  }

  int width_ = 0, height_ = 0, channels_ = 0, lights_ = 0, band_rows_ = 64;
  bool has_ambient_ = false;
  size_t row_bytes_ = 0;  // 0 until the first frame is decoded
  std::mutex layout_mutex_;
  std::vector<int> saturation_;
  ScratchFile file_;
};

// Frames decoded by rows as the solve asks for their bands: no scratch file, and decoding
// overlaps solving (RunPhotometricStereo's reader thread asks for the next bands while its
// workers solve the last). A band of every frame is decoded on `threads` threads, a frame each.
class StreamedImageStack : public ImageStack {
 public:
  int width() const override { return readers_[0]->width(); }
  int height() const override { return readers_[0]->height(); }
  int channels() const override { return readers_[0]->channels(); }
  int lights() const override { return lights_; }
  int saturation_level(int light) const override { return readers_[light]->saturation_level(); }
  bool has_ambient() const override { return static_cast<int>(readers_.size()) > lights_; }

  Status ReadRows(int y0, int rows, std::vector<cv::Mat>* images, cv::Mat* ambient) override {
    if (!failure_.ok()) return failure_;  // some frames moved on, others did not: not to be read past
    if (y0 < 0 || rows <= 0 || y0 + rows > height()) return InvalidInput("photometric: rows out of range");
    if (y0 != next_row_) {
      return InvalidInput("photometric: frames decoded by rows are read from the top in order (asked for row " +
                          std::to_string(y0) + ", the next is " + std::to_string(next_row_) + ")");
    }
    images->resize(lights_);
    const int frames = static_cast<int>(readers_.size());
    std::vector<cv::Mat*> outs(frames);
    for (int f = 0; f < frames; ++f) {
      outs[f] = f < lights_ ? &(*images)[f] : ambient;
      outs[f]->create(rows, width(), CV_16UC(channels()));
    }
    const std::vector<Status> results =
        EachOnThreads(frames, threads_, [&](int f) { return readers_[f]->ReadNext(outs[f]); });
    for (const Status& result : results) {
      if (!result.ok()) {
        failure_ = result;  // the first frame's error of the list
        return failure_;
      }
    }
    next_row_ += rows;
    return Status::Ok();
  }

  // Readers for every frame (the lights', then the ambient's), all of one shape.
  static std::unique_ptr<ImageStack> Make(std::vector<std::unique_ptr<RowImageReader>> readers, int lights,
                                          int threads) {
    auto stack = std::unique_ptr<StreamedImageStack>(new StreamedImageStack());
    stack->readers_ = std::move(readers);
    stack->lights_ = lights;
    stack->threads_ = threads;
    return stack;
  }

 private:
  StreamedImageStack() = default;
  std::vector<std::unique_ptr<RowImageReader>> readers_;
  int lights_ = 0, threads_ = 1, next_row_ = 0;
  Status failure_ = Status::Ok();
};

// Every frame opened by rows, or an empty vector when one cannot be (the caller decodes them
// whole); an error names the first unreadable file, or the first of another shape than the first.
StatusOr<std::vector<std::unique_ptr<RowImageReader>>> OpenByRows(const std::vector<fs::path>& frames,
                                                                  const RowReaderOpener& open_rows) {
  std::vector<std::unique_ptr<RowImageReader>> readers;
  for (const fs::path& frame : frames) {
    StatusOr<std::unique_ptr<RowImageReader>> reader = open_rows(frame);
    if (!reader.ok()) return reader.status().WithContext("photometric: frame");
    if (!*reader) return std::vector<std::unique_ptr<RowImageReader>>();
    const RowImageReader& r = **reader;
    const cv::Vec3i shape(r.width(), r.height(), r.channels());
    if (r.channels() != 1 && r.channels() != 3)
      return Failed(frame.string() + ": row reader gave neither 1 nor 3 channels");
    if (!readers.empty()) {
      const cv::Vec3i first(readers[0]->width(), readers[0]->height(), readers[0]->channels());
      if (shape != first) return ShapeMismatch(frame, shape, frames[0], first);
    }
    readers.push_back(std::move(*reader));
  }
  return readers;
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
                                                     int band_rows, int threads, const RowReaderOpener& open_rows) {
  if (files.empty()) return InvalidInput("photometric: no images");
  if (threads < 0) return InvalidInput("photometric: decode threads must be >= 0");
  if (threads == 0) threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  std::vector<fs::path> frames = files;
  if (!ambient.empty()) frames.push_back(ambient);
  if (open_rows) {
    M23_ASSIGN_OR_RETURN(std::vector<std::unique_ptr<RowImageReader>> readers, OpenByRows(frames, open_rows));
    if (!readers.empty()) {
      return StreamedImageStack::Make(std::move(readers), static_cast<int>(files.size()), threads);
    }
  }
  return DiskImageStack::Open(frames, !ambient.empty(), decode, scratch_dir, band_rows, threads);
}

Status PsOptions::Check() const {
  M23_RETURN_IF_ERROR(CheckOptionFields(*this).WithContext("ps"));
  if (near_light) {
    Status s = intrinsics.Check();
    if (!s.ok()) return s.WithContext("ps: intrinsics (needed by near_light)");
    if (!(near_depth >= 0) || !std::isfinite(near_depth)) {
      return InvalidInput("ps: near_depth: must be >= 0 (0: depth map only), got " + std::to_string(near_depth));
    }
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
  const ps_internal::ViewConstants view = ps_internal::ViewConstants::Make(options, lights, stack);

  PsResult result;
  result.lights = m;
  // Not initialised here: the workers write every pixel (zeros where nothing is solved), so the
  // outputs' pages are first touched in parallel, and in 2 MB pages (core/large_mat.h).
  result.normals.normals = NewLargeMat(height, width, CV_32FC3);
  result.normals.mask = NewLargeMat(height, width, CV_8UC1);
  result.albedo = NewLargeMat(height, width, CV_32FC(channels));
  result.confidence = NewLargeMat(height, width, CV_32FC1);
  std::vector<ps_internal::BlockTotals> row_totals(height);

  // The rows of a band, solved into the outputs (every pixel written, zeros where unsolved).
  struct Band {
    std::vector<cv::Mat> images;
    cv::Mat ambient;
  };
  const bool has_ambient = stack.has_ambient();
  auto solve_rows = [&](const Band& band, int band_y0, int r0, int r1, ps_internal::BlockSolver& solver,
                        std::vector<const uint16_t*>& pointers, std::vector<Eigen::Vector3f>& points) {
    for (int r = r0; r < r1; ++r) {
      const int y = band_y0 + r;
      const uint8_t* mask_row = mask.empty() ? nullptr : mask.ptr<uint8_t>(y);
      if (options.near_light) {
        const CameraIntrinsics& k = options.intrinsics;
        for (int x = 0; x < width; ++x) {
          const double z = depth.empty() ? options.near_depth : depth.at<float>(y, x);
          const Eigen::Vector3d ray = k.HasDistortion() ? k.Unproject(Eigen::Vector2d(x, y))
                                                        : Eigen::Vector3d((x - k.cx) / k.fx, (y - k.cy) / k.fy, 1.0);
          points[x] = (ray * z).cast<float>();
        }
      }
      std::memset(result.normals.normals.ptr(y), 0, width * 3 * sizeof(float));
      std::memset(result.normals.mask.ptr(y), 0, width);
      std::memset(result.albedo.ptr(y), 0, width * channels * sizeof(float));
      std::memset(result.confidence.ptr(y), 0, width * sizeof(float));
      for (int x0 = 0; x0 < width; x0 += ps_internal::kBlockPixels) {
        const int count = std::min(ps_internal::kBlockPixels, width - x0);
        if (mask_row && std::all_of(mask_row + x0, mask_row + x0 + count, [](uint8_t v) { return v == 0; })) {
          continue;
        }
        for (int i = 0; i < m; ++i) pointers[i] = band.images[i].ptr<uint16_t>(r) + x0 * channels;
        ps_internal::BlockInput in;
        in.count = count;
        in.rows = pointers.data();
        in.ambient = has_ambient ? band.ambient.ptr<uint16_t>(r) + x0 * channels : nullptr;
        in.mask = mask_row ? mask_row + x0 : nullptr;
        in.points = options.near_light ? &points[x0] : nullptr;
        ps_internal::BlockOutput out;
        out.normals = result.normals.normals.ptr<float>(y) + 3 * x0;
        out.albedo = result.albedo.ptr<float>(y) + channels * x0;
        out.confidence = result.confidence.ptr<float>(y) + x0;
        out.mask = result.normals.mask.ptr<uint8_t>(y) + x0;
        solver.Solve(in, out, &row_totals[y]);
      }
    }
  };

  // The pipeline: a reader thread fills a ring of band buffers in order; `threads` workers (this
  // thread one of them) take chunks of rows in order, each waiting for its band, and a buffer is
  // refilled when its band's last chunk is done. No barrier between bands. With `prefetch_bands`
  // off the ring holds one band, so reading and solving alternate.
  const int tile = options.tile_rows;
  const int threads = options.threads > 0 ? options.threads : std::max(1, cv::getNumThreads());
  const int bands = (height + tile - 1) / tile;
  const int chunk_rows = std::max(1, tile / (4 * threads));  // a few chunks a thread in each band
  const int chunks_per_band = (tile + chunk_rows - 1) / chunk_rows;
  struct Slot {
    Band band;
    int index = -1;  // the band held, -1 when free
    bool ready = false;
    int remaining = 0;  // its chunks not yet solved
  };
  std::vector<Slot> ring(options.prefetch_bands ? 3 : 1);
  std::mutex mutex;
  std::condition_variable changed;
  bool failed = false;
  Status status;
  int bands_done = 0;
  Progress progress("photometric stereo", height);
  std::thread reader([&] {
    for (int b = 0; b < bands; ++b) {
      Slot& slot = ring[b % ring.size()];
      {
        std::unique_lock<std::mutex> lock(mutex);
        changed.wait(lock, [&] { return failed || slot.index == -1; });
        if (failed) return;
        slot.index = b;
      }
      const int y0 = b * tile;
      Status read = stack.ReadRows(y0, std::min(tile, height - y0), &slot.band.images, &slot.band.ambient);
      std::lock_guard<std::mutex> lock(mutex);
      if (!read.ok()) {
        failed = true;
        status = read;
      } else {
        slot.ready = true;
        slot.remaining = chunks_per_band;
      }
      changed.notify_all();
      if (failed) return;
    }
  });
  std::atomic<int> next_chunk{0};
  double main_wait_seconds = 0;
  auto work = [&](double* wait_seconds) {
    ps_internal::BlockSolver solver(view);
    std::vector<const uint16_t*> pointers(m);
    std::vector<Eigen::Vector3f> points(options.near_light ? width : 0);
    for (int t = next_chunk++; t < bands * chunks_per_band; t = next_chunk++) {
      const int b = t / chunks_per_band, y0 = b * tile, rows = std::min(tile, height - y0);
      const int r0 = (t % chunks_per_band) * chunk_rows, r1 = std::min(r0 + chunk_rows, rows);
      Slot& slot = ring[b % ring.size()];
      {
        const auto wait_start = Clock::now();
        std::unique_lock<std::mutex> lock(mutex);
        changed.wait(lock, [&] { return failed || (slot.index == b && slot.ready); });
        if (wait_seconds) *wait_seconds += SecondsSince(wait_start);
        if (failed) return;
      }
      if (r0 < r1) solve_rows(slot.band, y0, r0, r1, solver, pointers, points);
      std::lock_guard<std::mutex> lock(mutex);
      if (--slot.remaining == 0) {
        slot.index = -1;
        slot.ready = false;
        progress.Update(std::min(height, ++bands_done * tile));
        changed.notify_all();
      }
    }
  };
  std::vector<std::thread> workers;
  for (int t = 1; t < threads; ++t) workers.emplace_back(work, nullptr);
  work(&main_wait_seconds);
  for (std::thread& worker : workers) worker.join();
  reader.join();
  result.read_seconds = main_wait_seconds;
  progress.Finish();
  M23_RETURN_IF_ERROR(status);

  double inliers = 0, residual = 0;
  for (const ps_internal::BlockTotals& row : row_totals) {
    result.pixels += row.pixels;
    result.rejected += row.rejected;
    result.robust_pixels += row.robust_pixels;
    inliers += row.inliers;
    residual += row.residual;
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
      const cv::Vec3f ea = estimate.normals.at<cv::Vec3f>(y, x), eb = truth.normals.at<cv::Vec3f>(y, x);
      const Eigen::Vector3d a(ea[0], ea[1], ea[2]), b(eb[0], eb[1], eb[2]);
      if (!(a.norm() > 0) || !(b.norm() > 0)) continue;
      // In double and by atan2: a float dot product of two unit vectors rounds 1 - cos below
      // 0.02 degree, which is where a good solver's errors are.
      errors.push_back(std::atan2(a.cross(b).norm(), a.dot(b)) * 180.0 / M_PI);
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
