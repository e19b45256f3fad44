#include "capture/rig_devices.h"

#include <signal.h>
#include <stdlib.h>
#include <unistd.h>

#include <cerrno>

#include "capture/virtual/scene.h"
#include "capture/virtual/shot.h"

namespace m23 {
namespace fs = std::filesystem;

namespace {

constexpr char kWorkPrefix[] = "merge23d-virtual-rig-";

// The virtual turntable: what the next exposures show.
class VirtualStage final : public Stage {
 public:
  explicit VirtualStage(virtual_rig::VirtualRig* rig) : rig_(rig) {}
  Status MoveToView(int view, const std::string&) override { return rig_->SetView(view); }

 private:
  virtual_rig::VirtualRig* rig_;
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
  M23_ASSIGN_OR_RETURN(devices->virtual_rig_, virtual_rig::VirtualRig::Start(v));
  devices->camera_ = devices->virtual_rig_->camera_options(rig.camera);
  devices->controller_.port = devices->virtual_rig_->light_port();
  devices->scene_ = rig.virtual_scene;
  devices->stage_ = std::make_unique<VirtualStage>(devices->virtual_rig_.get());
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
  return scene->WriteTruth(session_dir);
}

std::vector<Rigid3d> NominalViewPoses(const RigConfig& rig) {
  std::vector<Rigid3d> poses;
  if (!rig.is_virtual || !rig.virtual_scene) return poses;
  for (int v = 0; v < rig.capture.views; ++v) poses.push_back(virtual_rig::TurntablePose(*rig.virtual_scene, v));
  return poses;
}

RigDevices::~RigDevices() {
  stage_.reset();
  virtual_rig_.reset();
  std::error_code ignored;
  if (!work_dir_.empty()) fs::remove_all(work_dir_, ignored);
}

}  // namespace m23
