#include "capture/virtual/shot.h"

#include <fmt/format.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <tiffio.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <thread>
#include <utility>

#include "capture/virtual/internal/dng_writer.h"
#include "core/file_util.h"
#include "drivers/camera/camera.h"
#include "image/decode.h"

namespace m23::virtual_rig {

namespace fs = std::filesystem;

namespace {

// "key=value key=value" -> value of `key`, or "".
std::string Field(const std::string& line, const std::string& key) {
  std::istringstream in(line);
  std::string token;
  while (in >> token) {
    if (token.rfind(key + "=", 0) == 0) return token.substr(key.size() + 1);
  }
  return "";
}

}  // namespace

StatusOr<uint64_t> ParseLitMask(const std::string& state_line) {
  const std::string mask = Field(state_line, "mask");
  try {
    size_t used = 0;
    const uint64_t value = std::stoull(mask, &used, 16);
    if (used == mask.size()) return value;
  } catch (const std::exception&) {
  }
  return InvalidInput("expected 'mask=0x...' in the simulator's state line, got '" + state_line + "'");
}

namespace {

// The state of a simulator's state line; `source` names it in errors.
StatusOr<RigState> ParseRigState(const std::string& line, const std::string& source) {
  RigState state;
  auto mask = ParseLitMask(line);
  if (!mask.ok()) return InvalidInput(source + ": " + mask.status().message());
  state.lit_mask = *mask;
  const std::string steps = Field(line, "stage");
  try {
    size_t used = 0;
    state.turntable_steps = std::stoll(steps, &used);
    if (used != steps.size()) throw std::invalid_argument(steps);
  } catch (const std::exception&) {
    return InvalidInput(source + ": expected 'stage=STEPS' (the turntable's position), got '" + line + "'");
  }
  return state;
}

// One line-oriented exchange with the simulator's status socket.
class SimSocket {
 public:
  static StatusOr<SimSocket> Connect(const fs::path& path) {
    SimSocket s;
    s.fd_ = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    if (s.fd_ < 0) return IoError("virtual rig: socket(AF_UNIX) failed");
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    std::snprintf(addr.sun_path, sizeof addr.sun_path, "%s", path.c_str());
    if (::connect(s.fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
      return NotFound("virtual rig: cannot connect to the firmware simulator's socket " + path.string() +
                      " (is it running?)");
    }
    timeval tv{1, 0};  // a simulator that does not answer within a second is stuck
    ::setsockopt(s.fd_, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    return s;
  }
  SimSocket() = default;
  SimSocket(SimSocket&& o) noexcept : fd_(std::exchange(o.fd_, -1)) {}
  SimSocket& operator=(SimSocket&& o) noexcept {
    std::swap(fd_, o.fd_);
    return *this;
  }
  ~SimSocket() {
    if (fd_ >= 0) ::close(fd_);
  }
  StatusOr<std::string> Ask(const std::string& command) {
    const std::string line = command + "\n";
    if (::send(fd_, line.data(), line.size(), MSG_NOSIGNAL) != static_cast<ssize_t>(line.size())) {
      return IoError("virtual rig: the firmware simulator's socket refused '" + command + "'");
    }
    std::string reply;
    char c = 0;
    while (reply.size() < 4096) {
      if (::recv(fd_, &c, 1, 0) != 1) return Timeout("virtual rig: no answer to '" + command + "' from the simulator");
      if (c == '\n') return reply;
      reply += c;
    }
    return IoError("virtual rig: an endless line from the simulator");
  }

 private:
  int fd_ = -1;
};

}  // namespace

StatusOr<RigState> ReadRigState(const fs::path& dir) {
  const fs::path lights = dir / "lights.state";
  auto text = ReadTextFile(lights);
  if (!text.ok()) {
    return NotFound("virtual rig: cannot read " + lights.string() +
                    " (is the firmware simulator running?): " + text.status().message());
  }
  return ParseRigState(*text, lights.string());
}

StatusOr<RigState> ExposeWithXSync(const fs::path& dir) {
  M23_ASSIGN_OR_RETURN(SimSocket sim, SimSocket::Connect(dir / kSimSocketName));
  M23_ASSIGN_OR_RETURN(const std::string closed, sim.Ask("xsync 1"));
  if (closed != "ok") return IoError("virtual rig: the simulator answered '" + closed + "' to 'xsync 1'");
  // The contact is applied at the simulator's next quantum (100 us of simulated time); the
  // firmware lights an armed channel within microseconds of the edge.
  StatusOr<RigState> seen = InvalidInput("virtual rig: the X-sync contact never showed closed");
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(500);
  for (int settled = 0; std::chrono::steady_clock::now() < deadline;) {
    M23_ASSIGN_OR_RETURN(const std::string line, sim.Ask("state"));
    if (Field(line, "xsync") == "1" && ++settled >= 3) {
      seen = ParseRigState(line, "the simulator's state");
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  M23_ASSIGN_OR_RETURN(const std::string opened, sim.Ask("xsync 0"));
  if (opened != "ok") return IoError("virtual rig: the simulator answered '" + opened + "' to 'xsync 0'");
  return seen;
}

StatusOr<RigState> ReadShotState(const fs::path& dng) {
  TIFF* tif = TIFFOpen(dng.c_str(), "r");
  if (!tif) return InvalidInput(dng.string() + ": cannot open as TIFF/DNG");
  char* text = nullptr;
  std::string description;
  if (TIFFGetField(tif, TIFFTAG_IMAGEDESCRIPTION, &text) == 1 && text) description = text;
  TIFFClose(tif);
  if (description.rfind("merge23d virtual rig:", 0) != 0) {
    return InvalidInput(dng.string() + ": no virtual rig state in its ImageDescription");
  }
  RigState state;
  M23_ASSIGN_OR_RETURN(state.lit_mask, ParseLitMask(description));
  try {
    state.turntable_steps = std::stoll(Field(description, "stage"));
    if (const std::string flash = Field(description, "flash_m"); !flash.empty()) {
      Eigen::Vector3d p;
      if (std::sscanf(flash.c_str(), "%lf,%lf,%lf", &p.x(), &p.y(), &p.z()) != 3) throw std::invalid_argument(flash);
      state.flash_position_m = p;
    }
  } catch (const std::exception&) {
    return InvalidInput(dng.string() + ": no 'stage=' (or a bad 'flash_m=') in '" + description + "'");
  }
  return state;
}

StatusOr<ShotRequest> ShotRequestFromEnvironment(const std::map<std::string, std::string>& env, const fs::path& rig_dir,
                                                 bool xsync) {
  ShotRequest request;
  if (xsync) {
    M23_ASSIGN_OR_RETURN(request.state, ExposeWithXSync(rig_dir));
  } else {
    M23_ASSIGN_OR_RETURN(request.state, ReadRigState(rig_dir));
  }
  auto get = [&](const std::string& key) -> std::string {
    const auto it = env.find(key);
    return it == env.end() ? "" : it->second;
  };
  if (const std::string shot = get("M23_VCAM_SHOT"); !shot.empty()) {
    try {
      request.shot = std::stoull(shot);
    } catch (const std::exception&) {
      return InvalidInput("M23_VCAM_SHOT: expected a shot number, got '" + shot + "'");
    }
  }
  request.raw = get("M23_VCAM_RAW") != "0";
  request.jpeg = get("M23_VCAM_JPEG") == "1";
  if (!request.raw && !request.jpeg) request.raw = true;
  if (const std::string shutter = get("M23_VCAM_SHUTTERSPEED"); !shutter.empty()) {
    M23_ASSIGN_OR_RETURN(request.exposure_s, ParseShutterSpeed(shutter));
  }
  if (const std::string iso = get("M23_VCAM_ISO"); !iso.empty()) {
    try {
      request.iso = std::stod(iso);
    } catch (const std::exception&) {
      return InvalidInput("M23_VCAM_ISO: expected a number, got '" + iso + "'");
    }
    if (!(request.iso > 0)) return InvalidInput("M23_VCAM_ISO: expected > 0, got '" + iso + "'");
  }
  return request;
}

Status WriteShot(const VirtualScene& scene, const ShotRequest& request, const fs::path& out_dir,
                 const std::string& stem) {
  const VirtualSceneOptions& o = scene.options();
  RigState state = request.state;
  if (o.flash_channel >= 0 && ((state.lit_mask >> o.flash_channel) & 1u)) {
    state.flash_position_m = scene.HandheldFlashPosition(request.shot);
  }
  const cv::Mat radiance =
      scene.RenderRadianceAt(TurntablePoseAtSteps(o, state.turntable_steps), state.lit_mask, state.flash_position_m);
  // ISO scales the gain: the same exposure at ISO 200 gives twice the counts.
  const cv::Mat counts = scene.Expose(radiance, request.exposure_s * request.iso / 100.0, request.shot);
  if (request.raw) {
    DngSpec spec;
    spec.width = counts.cols;
    spec.height = counts.rows;
    spec.samples = 3;
    spec.pixels.resize(static_cast<size_t>(counts.total()) * 3);
    for (int y = 0; y < counts.rows; ++y) {
      const auto* row = counts.ptr<cv::Vec3w>(y);
      for (int x = 0; x < counts.cols; ++x) {
        const size_t i = (static_cast<size_t>(y) * counts.cols + x) * 3;
        spec.pixels[i] = row[x][2];  // R, G, B in the file; B, G, R in OpenCV
        spec.pixels[i + 1] = row[x][1];
        spec.pixels[i + 2] = row[x][0];
      }
    }
    spec.description = fmt::format("merge23d virtual rig: mask=0x{:x} stage={}", state.lit_mask, state.turntable_steps);
    if (state.flash_position_m) {
      spec.description += fmt::format(" flash_m={:.9g},{:.9g},{:.9g}", state.flash_position_m->x(),
                                      state.flash_position_m->y(), state.flash_position_m->z());
    }
    spec.black_level = o.black_level;
    spec.white_level = static_cast<uint32_t>(o.white_level);
    spec.exposure_s = request.exposure_s;
    spec.iso = static_cast<uint16_t>(std::lround(request.iso));
    spec.model = "Virtual DSLR";
    M23_RETURN_IF_ERROR(WriteDng(out_dir / (stem + ".dng"), spec));
  }
  if (request.jpeg || request.png) {
    // As a camera's JPEG engine: black subtracted, scaled to the white level, sRGB curve.
    cv::Mat jpeg(counts.size(), CV_8UC3);
    const double range = o.white_level - o.black_level;
    for (int y = 0; y < counts.rows; ++y) {
      const auto* in = counts.ptr<cv::Vec3w>(y);
      auto* out = jpeg.ptr<cv::Vec3b>(y);
      for (int x = 0; x < counts.cols; ++x) {
        for (int c = 0; c < 3; ++c) {
          const double linear = std::clamp((in[x][c] - o.black_level) / range, 0.0, 1.0);
          const double encoded = linear <= 0.0031308 ? 12.92 * linear : 1.055 * std::pow(linear, 1 / 2.4) - 0.055;
          out[x][c] = static_cast<uint8_t>(std::lround(255 * encoded));
        }
      }
    }
    if (request.jpeg) {
      const fs::path path = out_dir / (stem + ".jpg");
      if (!cv::imwrite(path.string(), jpeg, {cv::IMWRITE_JPEG_QUALITY, 95})) {
        return IoError("virtual rig: cannot write " + path.string());
      }
    }
    if (request.png && !cv::imwrite((out_dir / (stem + ".png")).string(), jpeg)) {
      return IoError("virtual rig: cannot write " + (out_dir / (stem + ".png")).string());
    }
  }
  return Status::Ok();
}

}  // namespace m23::virtual_rig
