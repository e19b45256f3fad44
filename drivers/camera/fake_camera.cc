#include "drivers/camera/fake_camera.h"

#include <algorithm>

#include "core/file_util.h"
#include "core/hash.h"
#include "drivers/camera/file_check.h"

namespace m23 {
namespace fs = std::filesystem;

Status FakeCameraOptions::Check() const {
  if (generated_bytes < 16) {
    return InvalidInput("fake_camera.generated_bytes: must be >= 16, got " + std::to_string(generated_bytes));
  }
  return Status::Ok();
}

FakeCamera::FakeCamera(FakeCameraOptions options)
    : options_(std::move(options)), info_{options_.model, options_.port}, rng_state_(options_.seed * 2654435761u + 1) {
  const Status valid = options_.Check();
  M23_CHECK(valid.ok()) << valid.message();
  settings_ = {
      {"iso", "iso", "ISO Speed", "100", {"100", "200", "400", "800", "1600"}, false},
      {"shutter", "shutterspeed", "Shutter Speed", "1/60", {"1/250", "1/125", "1/60", "1/30", "1/15", "1"}, false},
      {"aperture", "aperture", "Aperture", "8", {"4", "5.6", "8", "11", "16"}, false},
      {"image_format",
       "imageformat",
       "Image Format",
       "RAW + Large Fine JPEG",
       {"RAW", "Large Fine JPEG", "RAW + Large Fine JPEG"},
       false},
      {"capture_target", "capturetarget", "Capture Target", "Internal RAM", {"Internal RAM", "Memory card"}, false},
  };
}

void FakeCamera::FailNext(Status status, int count) {
  for (int i = 0; i < count; ++i) faults_.push_back(status);
}

void FakeCamera::CorruptNext(int count) {
  corrupt_ += count;
}

Status FakeCamera::NextFault() {
  if (faults_.empty()) return Status::Ok();
  Status s = faults_.front();
  faults_.pop_front();
  return s;
}

StatusOr<std::string> FakeCamera::Summary() {
  M23_RETURN_IF_ERROR(NextFault());
  std::string s = "Model: " + info_.model + "\n";
  for (const SettingInfo& setting : settings_) s += setting.name + ": " + setting.value + "\n";
  return s;
}

StatusOr<std::vector<SettingInfo>> FakeCamera::ListSettings() {
  M23_RETURN_IF_ERROR(NextFault());
  return settings_;
}

StatusOr<SettingInfo> FakeCamera::GetSetting(const std::string& name) {
  M23_RETURN_IF_ERROR(NextFault());
  for (const SettingInfo& s : settings_)
    if (s.name == name || s.widget == name) return s;
  return NotFound("camera " + info_.model + " has no setting '" + name + "'");
}

Status FakeCamera::SetSetting(const std::string& name, const std::string& value) {
  M23_RETURN_IF_ERROR(NextFault());
  for (SettingInfo& s : settings_) {
    if (s.name != name && s.widget != name) continue;
    if (std::find(s.choices.begin(), s.choices.end(), value) == s.choices.end()) {
      std::string offered;
      for (const std::string& c : s.choices) offered += (offered.empty() ? "" : ", ") + c;
      return InvalidInput("setting '" + name + "' (" + s.widget + "): the camera does not offer '" + value +
                          "'; it offers: " + offered);
    }
    s.value = value;
    return Status::Ok();
  }
  return NotFound("camera " + info_.model + " has no setting '" + name + "'");
}

std::string FakeCamera::RandomBytes(int n) {
  std::string s(static_cast<size_t>(n), '\0');
  for (char& c : s) {
    rng_state_ = rng_state_ * 6364136223846793005ull + 1442695040888963407ull;
    c = static_cast<char>(rng_state_ >> 56);
  }
  return s;
}

std::string FakeCamera::GeneratedJpeg() {
  return "\xFF\xD8" + RandomBytes(options_.generated_bytes - 4) + "\xFF\xD9";
}

StatusOr<std::string> FakeCamera::CapturePreview() {
  M23_RETURN_IF_ERROR(NextFault());
  ++preview_count_;
  live_view_ = true;
  if (options_.render) return options_.render(0, "preview.jpg");
  return GeneratedJpeg();
}

Status FakeCamera::EndPreview() {
  M23_RETURN_IF_ERROR(NextFault());
  live_view_ = false;
  return Status::Ok();
}

StatusOr<CaptureResult> FakeCamera::Capture(const CaptureRequest& request) {
  M23_RETURN_IF_ERROR(NextFault());
  M23_RETURN_IF_ERROR(EnsureDirectory(request.out_dir));
  ++capture_count_;
  const std::string& format = settings_[3].value;
  char stem[32];
  std::snprintf(stem, sizeof stem, "IMG_%04d", capture_count_ % 10000);
  std::vector<std::pair<std::string, std::string>> shot;  // name, bytes
  if (options_.render) {
    if (format.find("RAW") != std::string::npos) shot.emplace_back(stem + std::string(".DNG"), "");
    if (format.find("JPEG") != std::string::npos) shot.emplace_back(stem + std::string(".JPG"), "");
    for (auto& [name, bytes] : shot) {
      M23_ASSIGN_OR_RETURN(bytes, options_.render(capture_count_, name));
    }
  } else if (!options_.image_files.empty()) {
    const std::string& source = options_.image_files[(capture_count_ - 1) % options_.image_files.size()];
    M23_ASSIGN_OR_RETURN(std::string bytes, ReadTextFile(source));
    std::string ext = fs::path(source).extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::toupper(c); });
    shot.emplace_back(stem + ext, std::move(bytes));
  } else {
    const int n = options_.generated_bytes;
    if (format.find("RAW") != std::string::npos) {
      shot.emplace_back(stem + std::string(".DNG"), std::string("II*\0", 4) + RandomBytes(n - 4));
    }
    if (format.find("JPEG") != std::string::npos) shot.emplace_back(stem + std::string(".JPG"), GeneratedJpeg());
  }
  CaptureResult result;
  last_shot_.clear();
  for (auto& [name, bytes] : shot) {
    last_shot_[name] = bytes;
    CapturedFile file;
    file.camera_folder = "/DCIM/100FAKE";
    file.camera_name = name;
    file.path = request.out_dir / (request.name_prefix + name);
    const bool corrupt = corrupt_ > 0;
    if (corrupt) --corrupt_;
    AtomicOutput output(file.path);
    M23_RETURN_IF_ERROR(WriteFileAtomic(output.temp_path(), corrupt ? bytes.substr(0, bytes.size() / 2) : bytes));
    M23_RETURN_IF_ERROR(CheckDownloadedFile(output.temp_path(), name, static_cast<int64_t>(bytes.size())));
    M23_ASSIGN_OR_RETURN(file.sha256, Sha256OfFile(output.temp_path()));
    M23_RETURN_IF_ERROR(output.Commit());
    file.size_bytes = bytes.size();
    result.files.push_back(std::move(file));
  }
  return result;
}

}  // namespace m23
