#include "bench/soak_bench.h"

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <map>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <set>

#include "capture/session/sequencer.h"
#include "capture/session/session.h"
#include "core/file_util.h"
#include "core/logging.h"
#include "drivers/camera/fake_camera.h"
#include "drivers/light/light_controller.h"
#include "firmware/sim/light_sim.h"

namespace m23::bench {
namespace fs = std::filesystem;
namespace {

constexpr int kAmbientLevel = 12;  // 8-bit level of a frame with no LED lit
constexpr int kLitLevel = 100;     // added by a lit LED, plus kLevelStep x its channel
constexpr int kLevelStep = 4;

int LevelOf(int channel) {
  return channel < 0 ? kAmbientLevel : kAmbientLevel + kLitLevel + kLevelStep * channel;
}

// The channel whose level is nearest to a frame's median level (kAmbientLight for none).
int ChannelOfLevel(double level) {
  if (level < (kAmbientLevel + LevelOf(0)) / 2.0) return kAmbientLight;
  return static_cast<int>(std::lround((level - kAmbientLevel - kLitLevel) / kLevelStep));
}

class NoStage final : public Stage {
 public:
  Status MoveToView(int, const std::string&) override { return Status::Ok(); }
};

struct Injected {
  int busy = 0, timeout = 0, corrupt = 0, disconnect = 0, controller_reset = 0;
  Json ToJson() const {
    return {{"busy", busy},
            {"timeout", timeout},
            {"corrupt", corrupt},
            {"disconnect", disconnect},
            {"controller_reset", controller_reset}};
  }
};

}  // namespace

Status SoakBenchOptions::Check() const {
  if (views < 1 || views > 1000) return InvalidInput("views: expected 1 to 1000, got " + std::to_string(views));
  if (lights < 1 || lights > 32) return InvalidInput("lights: expected 1 to 32, got " + std::to_string(lights));
  for (const auto& [name, p] : {std::pair{"busy", busy}, std::pair{"timeout", timeout}, std::pair{"corrupt", corrupt},
                                std::pair{"disconnect", disconnect}, std::pair{"controller_reset", controller_reset}}) {
    if (!(p >= 0 && p <= 0.5)) return InvalidInput(std::string(name) + ": expected a probability in [0, 0.5]");
  }
  if (!(line_flip >= 0 && line_flip <= 0.01)) return InvalidInput("line_flip: expected a probability in [0, 0.01]");
  if (!(line_drop >= 0 && line_drop <= 0.01)) return InvalidInput("line_drop: expected a probability in [0, 0.01]");
  if (max_resumes < 0 || max_resumes > 10000) return InvalidInput("max_resumes: expected 0 to 10000");
  return Status::Ok();
}

StatusOr<Json> RunSoakBench(const SoakBenchOptions& options) {
  M23_RETURN_IF_ERROR(options.Check());
  auto log = GetLogger("bench");
  const bool temporary = options.work.empty();
  const fs::path work =
      temporary ? fs::temp_directory_path() / ("merge23d-soak-" + std::to_string(::getpid())) : options.work;
  const fs::path session_dir = work / "session";
  std::error_code ignored;
  if (temporary) fs::remove_all(work, ignored);
  if (fs::exists(session_dir / "session.json")) {
    return InvalidInput("soak: " + session_dir.string() + " already holds a session; give an empty --work folder");
  }
  M23_RETURN_IF_ERROR(EnsureDirectory(work));
  struct Cleanup {
    bool on;
    fs::path dir;
    ~Cleanup() {
      std::error_code ec;
      if (on) fs::remove_all(dir, ec);
    }
  } cleanup{temporary, work};

  // The real firmware, its serial line noisy.
  firmware::LightSimOptions sim_options;
  sim_options.firmware_elf = options.firmware_elf.empty() ? M23_FIRMWARE_ELF : options.firmware_elf;
  sim_options.host_to_device = {options.line_flip, options.line_drop};
  sim_options.device_to_host = {options.line_flip, options.line_drop};
  sim_options.noise_seed = options.seed;
  sim_options.log_level = 0;
  std::string error;
  std::unique_ptr<firmware::LightSim> sim = firmware::LightSim::Create(sim_options, &error);
  if (!sim) return Failed("soak: the light simulator: " + error);
  sim->Start();
  LightControllerOptions controller_options;
  controller_options.port = sim->pty_name();
  controller_options.banner_timeout_ms = 0;
  controller_options.reply_timeout_ms = 300;
  M23_ASSIGN_OR_RETURN(std::unique_ptr<LightController> lights, OpenLightController(controller_options));

  // The camera: each frame shows the LED the firmware has lit during its exposure, and each
  // exposure may leave a fault for the calls after it.
  std::mt19937_64 rng(options.seed);
  std::uniform_real_distribution<double> uniform(0, 1);
  Injected injected;
  FakeCamera* camera_ptr = nullptr;
  FakeCameraOptions camera_options;
  camera_options.render = [&](int, const std::string& name) -> StatusOr<std::string> {
    if (name.size() < 4 || name.substr(name.size() - 4) != ".JPG") return InvalidInput("soak: JPEG frames only");
    const int lit = sim->LitChannel();
    cv::Mat image(24, 32, CV_8UC3, cv::Scalar::all(LevelOf(lit < -1 ? -1 : lit)));
    std::vector<uchar> bytes;
    if (!cv::imencode(".jpg", image, bytes, {cv::IMWRITE_JPEG_QUALITY, 95})) return IoError("soak: imencode failed");
    if (uniform(rng) < options.busy) ++injected.busy, camera_ptr->FailNext(Busy("soak: camera busy"));
    if (uniform(rng) < options.timeout) ++injected.timeout, camera_ptr->FailNext(Timeout("soak: camera timed out"));
    if (uniform(rng) < options.corrupt) ++injected.corrupt, camera_ptr->CorruptNext();
    if (uniform(rng) < options.disconnect) {
      ++injected.disconnect;
      camera_ptr->FailNext(Disconnected("soak: camera unplugged"));
    }
    if (uniform(rng) < options.controller_reset) ++injected.controller_reset, sim->Reset();
    return std::string(bytes.begin(), bytes.end());
  };
  FakeCamera camera(camera_options);
  camera_ptr = &camera;

  CapturePlan plan;
  plan.views.clear();
  for (int v = 0; v < options.views; ++v) plan.views.push_back("view" + std::to_string(v));
  for (int c = 0; c < options.lights; ++c) {
    LightInfo light;
    light.channel = c;
    plan.lights.push_back(light);
  }
  plan.camera_settings = {{"image_format", "Large Fine JPEG"}, {"iso", "200"}};
  plan.retry_backoff_ms = 1;
  NoStage stage;
  SequencerDevices devices;
  devices.camera = &camera;
  devices.lights = lights.get();
  devices.stage = &stage;
  SessionTarget target;
  target.dir = session_dir;
  target.rig_name = "soak";

  const auto start = std::chrono::steady_clock::now();
  int resumes = 0, retries = 0;
  CaptureSessionResult result;
  for (;;) {
    result = RunSequencer(plan, devices, target);
    retries += result.device_retries + result.frame_retries;
    if (result.usable()) break;
    if (resumes == options.max_resumes) break;
    ++resumes;
    log->info("soak: {} (resume {})", result.message, resumes);
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const StatusOr<LightStatus> status = lights->GetStatus();
  sim->Stop();

  // What the session holds: every planned frame exactly once, each showing its own light.
  M23_ASSIGN_OR_RETURN(const Session session, LoadSession(session_dir));
  std::set<std::pair<int, int>> planned;
  for (int v = 0; v < options.views; ++v) {
    planned.insert({v, kAmbientLight});
    for (int c = 0; c < options.lights; ++c) planned.insert({v, c});
  }
  std::map<std::pair<int, int>, int> journaled;
  M23_ASSIGN_OR_RETURN(const std::string journal, ReadTextFile(session_dir / "journal.jsonl"));
  size_t begin = 0;
  while (begin < journal.size()) {
    const size_t end = journal.find('\n', begin);
    const Json line = Json::parse(journal.substr(begin, end - begin), nullptr, false);
    begin = end == std::string::npos ? journal.size() : end + 1;
    if (line.is_object() && line.value("type", "") == "frame" && line.contains("frame")) {
      ++journaled[{line["frame"].value("view", -99), line["frame"].value("light", -99)}];
    }
  }
  int lost = 0, duplicated = 0, wrong_light = 0;
  for (const auto& key : planned) lost += session.FindFrame(key.first, key.second) == nullptr;
  for (const auto& [key, count] : journaled) duplicated += count - 1;
  for (const FrameRecord& frame : session.frames()) {
    const cv::Mat image = cv::imread(session.PathOf(frame.files.at(0)).string(), cv::IMREAD_GRAYSCALE);
    if (image.empty() || ChannelOfLevel(cv::mean(image)[0]) != frame.light) ++wrong_light;
  }
  const int frames = static_cast<int>(session.frames().size());
  return Json{{"exposures", camera.capture_count()},
              {"frames_planned", static_cast<int>(planned.size())},
              {"frames_recorded", frames},
              {"lost", lost},
              {"duplicated", duplicated},
              {"wrong_light", wrong_light},
              {"retries", retries},
              {"resumes", resumes},
              {"complete", result.usable()},
              {"last_message", result.message},
              {"controller_resets_seen", status.ok() ? status->resets_seen : -1},
              {"injected", injected.ToJson()},
              {"seconds", seconds},
              {"frames_per_second", frames / std::max(seconds, 1e-9)}};
}

}  // namespace m23::bench
