#include "capture/rig_devices.h"

#include <signal.h>
#include <stdlib.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>

#include "capture/virtual/scene.h"
#include "capture/virtual/shot.h"
#include "drivers/stage/turntable.h"
#include "reconstruct/synthetic.h"

namespace m23 {
namespace fs = std::filesystem;

namespace {

constexpr char kWorkPrefix[] = "merge23d-virtual-rig-";

// The turntable: homed before the first view (home_at_start), then each view at its angle; the
// angle reached is the view's stage angle in the session.
class TurntableStage final : public Stage {
 public:
  TurntableStage(std::unique_ptr<Turntable> table, std::vector<double> angles, bool home_first)
      : table_(std::move(table)), angles_(std::move(angles)), home_(home_first) {}
  Status MoveToView(int view, const std::string& name) override {
    if (view < 0 || view >= static_cast<int>(angles_.size())) {
      return InvalidInput("view " + std::to_string(view) + " (" + name + "): the turntable has " +
                          std::to_string(angles_.size()) + " stops");
    }
    if (home_) {
      M23_RETURN_IF_ERROR(table_->Home());
      home_ = false;
    }
    M23_ASSIGN_OR_RETURN(const TurntablePosition at, table_->MoveTo(angles_[view]));
    reached_deg_ = at.angle_deg;
    return Status::Ok();
  }
  std::optional<double> angle_deg() const override { return reached_deg_; }

 private:
  std::unique_ptr<Turntable> table_;
  std::vector<double> angles_;
  bool home_;
  std::optional<double> reached_deg_;
};

// Working folders of virtual rigs whose process is gone (killed with -9, say).
void RemoveOrphanedWorkDirs() {
  std::error_code list_error;
  for (const auto& entry : fs::directory_iterator(fs::temp_directory_path(), list_error)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind(kWorkPrefix, 0) != 0) continue;
    const pid_t pid = static_cast<pid_t>(std::atol(name.c_str() + sizeof kWorkPrefix - 1));
    if (pid > 0 && pid != getpid() && kill(pid, 0) != 0 && errno == ESRCH) {
      std::error_code ignored;
      fs::remove_all(entry.path(), ignored);
    }
  }
}

}  // namespace

StatusOr<std::unique_ptr<RigDevices>> RigDevices::Prepare(const RigConfig& rig, const RigDeviceOptions& options) {
  std::unique_ptr<RigDevices> devices(new RigDevices());
  devices->camera_ = rig.camera;
  devices->controller_ = rig.controller;
  if (!rig.is_virtual) return devices;

  RemoveOrphanedWorkDirs();
  std::string pattern = (fs::temp_directory_path() / (kWorkPrefix + std::to_string(getpid()) + "-XXXXXX")).string();
  if (!mkdtemp(pattern.data())) return IoError("cannot create the virtual rig's folder " + pattern);
  devices->work_dir_ = pattern;  // removed by the destructor from here on
  virtual_rig::VirtualRigOptions v;
  v.dir = devices->work_dir_;
  v.rig_file = fs::absolute(options.rig_file);
  v.render_executable = options.render_executable;
  v.firmware_elf = options.firmware_elf;
  v.sim_speed = options.sim_speed;
  v.xsync_wired = rig.light_mode == LightKind::kFlash ||
                  (rig.light_mode == LightKind::kHandheld && rig.handheld_trigger_channel >= 0);
  if (rig.virtual_scene) {
    v.turntable_steps_per_rev = rig.virtual_scene->turntable_steps_per_rev;
    v.turntable_start_steps =
        std::llround(rig.virtual_scene->turntable_start_deg * rig.virtual_scene->turntable_steps_per_rev / 360.0);
  }
  M23_ASSIGN_OR_RETURN(devices->virtual_rig_, virtual_rig::VirtualRig::Start(v));
  devices->camera_ = devices->virtual_rig_->camera_options(rig.camera);
  devices->controller_.port = devices->virtual_rig_->light_port();
  devices->scene_ = rig.virtual_scene;
  return devices;
}

std::string RigDevices::Description() const {
  if (!virtual_rig_)
    return "camera " + (camera_.port.empty() ? std::string("(any port)") : camera_.port) + ", light controller " +
           controller_.port;
  return "virtual rig: firmware on " + virtual_rig_->light_port() + ", camera at " +
         virtual_rig_->camera_root().string();
}

std::optional<Status> RigDevices::CheckPinHigh(int channel) const {
  if (!virtual_rig_) return std::nullopt;
  const std::string line = virtual_rig_->StateLine();
  auto mask = virtual_rig::ParseLitMask(line);
  if (!mask.ok()) return mask.status();
  if (!((*mask >> channel) & 1u)) return DeviceError("the simulated pin stayed low: " + line, 0);
  return Status::Ok();
}

Status RigDevices::WriteTruth(const fs::path& session_dir) const {
  if (!virtual_rig_ || !scene_) return Status::Ok();
  M23_ASSIGN_OR_RETURN(const auto scene, virtual_rig::VirtualScene::Create(*scene_));
  M23_RETURN_IF_ERROR(scene->WriteTruth(session_dir));
  if (scene_->flash_channel < 0) return Status::Ok();
  // The hand-held flash was somewhere else for every exposure: each view's lights, from where its
  // frames say the flash was held (truth/views/<v>/lights.json, keyed by the session's light).
  M23_ASSIGN_OR_RETURN(const Session session, LoadSession(session_dir));
  for (const ViewInfo& view : session.views()) {
    Json lights = Json::array();
    for (const FrameRecord* frame : session.FramesOfView(view.index)) {
      if (frame->light == kAmbientLight) continue;
      M23_ASSIGN_OR_RETURN(const virtual_rig::RigState shot,
                           virtual_rig::ReadShotState(session.PathOf(frame->files.front())));
      if (!shot.flash_position_m) continue;  // the flash did not fire: the frame check caught it
      lights.push_back(
          scene->LightTruth(frame->light, *shot.flash_position_m, scene_->flash_intensity, Eigen::Vector3d(1, 1, 1)));
    }
    M23_RETURN_IF_ERROR(WriteJsonFile(session_dir / "truth" / "views" / ViewDirName(view.index) / "lights.json",
                                      Json{{"lights", lights}}));
  }
  return Status::Ok();
}

std::optional<int64_t> RigDevices::SimulatedTurntableSteps() const {
  if (!virtual_rig_) return std::nullopt;
  return virtual_rig_->TurntableSteps();
}

StatusOr<std::unique_ptr<Stage>> OpenViewStage(const RigConfig& rig, LightController* lights, std::istream& in,
                                               std::ostream& out) {
  if (rig.stage.kind == "none") {
    if (rig.capture.views > 1) return std::unique_ptr<Stage>(std::make_unique<PromptStage>(in, out));
    return std::unique_ptr<Stage>(std::make_unique<FixedStage>());
  }
  M23_ASSIGN_OR_RETURN(auto table, OpenTurntable(rig.stage, lights));
  return std::unique_ptr<Stage>(std::make_unique<TurntableStage>(
      std::move(table), rig.stage.ViewAngles(rig.capture.views), rig.stage.home_at_start));
}

std::vector<Rigid3d> NominalViewPoses(const RigConfig& rig) {
  std::vector<Rigid3d> poses;
  if (!rig.is_virtual || !rig.virtual_scene) return poses;
  for (int v = 0; v < rig.capture.views; ++v) poses.push_back(virtual_rig::TurntablePose(*rig.virtual_scene, v));
  return poses;
}

RigDevices::~RigDevices() {
  virtual_rig_.reset();
  std::error_code ignored;
  if (!work_dir_.empty()) fs::remove_all(work_dir_, ignored);
}

}  // namespace m23
