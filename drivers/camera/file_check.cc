#include "drivers/camera/file_check.h"

#include <algorithm>
#include <cctype>
#include <fstream>

#include "core/file_names.h"

namespace m23 {
namespace fs = std::filesystem;

Status CheckDownloadedFile(const fs::path& path, const std::string& name, int64_t expected_size) {
  std::error_code ec;
  const auto size = static_cast<int64_t>(fs::file_size(path, ec));
  if (ec) return IoError(path.string() + ": cannot stat the downloaded file");
  if (expected_size >= 0 && size != expected_size) {
    return DeviceError("download of " + name + " is corrupted: got " + std::to_string(size) +
                           " bytes, the camera reported " + std::to_string(expected_size),
                       kCorruptedDataCode);
  }
  std::ifstream in(path, std::ios::binary);
  unsigned char head[8] = {0};
  in.read(reinterpret_cast<char*>(head), sizeof head);
  const std::string ext = LowerExtension(name);
  bool ok = true;
  std::string expected;
  if (ext == ".jpg" || ext == ".jpeg") {
    unsigned char tail[2] = {0};
    in.clear();
    in.seekg(-2, std::ios::end);
    in.read(reinterpret_cast<char*>(tail), 2);
    ok = size >= 4 && head[0] == 0xFF && head[1] == 0xD8 && tail[0] == 0xFF && tail[1] == 0xD9;
    expected = "a JPEG (FF D8 ... FF D9)";
  } else if (ext == ".dng" || ext == ".cr2" || ext == ".nef" || ext == ".arw" || ext == ".tif" || ext == ".tiff" ||
             ext == ".pef" || ext == ".orf") {
    const bool ii = head[0] == 'I' && head[1] == 'I' && (head[2] == 42 || head[2] == 0x52 || head[2] == 0x55);
    const bool mm = head[0] == 'M' && head[1] == 'M' && head[2] == 0 && (head[3] == 42 || head[3] == 0x4F);
    ok = ii || mm;
    expected = "a TIFF-based file (II*\\0 or MM\\0*)";
  } else if (ext == ".png") {
    ok = head[0] == 0x89 && head[1] == 'P' && head[2] == 'N' && head[3] == 'G';
    expected = "a PNG signature";
  }
  if (!ok) {
    return DeviceError("download of " + name + " is corrupted: expected " + expected + " in " + path.string(),
                       kCorruptedDataCode);
  }
  return Status::Ok();
}

}  // namespace m23
