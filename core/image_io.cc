#include "core/image_io.h"

#include <cstdlib>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/conventions.h"
#include "core/file_util.h"
#include "core/json.h"

namespace m23 {
namespace fs = std::filesystem;
namespace {

// OpenCV >= 4.5.2 reads and writes OpenEXR only when this variable is set; it is read on first
// use, so set it before any image call.
void EnableOpenExr() {
  static std::once_flag once;
  std::call_once(once, [] { ::setenv("OPENCV_IO_ENABLE_OPENEXR", "1", /*overwrite=*/0); });
}

Status ImwriteChecked(const fs::path& path, const cv::Mat& image, const std::vector<int>& params = {}) {
  EnableOpenExr();
  return WriteAtomically(path, [&](const fs::path& temp) -> Status {
    try {
      if (!cv::imwrite(temp.string(), image, params))
        return IoError(path.string() + ": OpenCV could not write the image");
    } catch (const cv::Exception& e) {
      return IoError(path.string() + ": OpenCV could not write the image: " + e.what());
    }
    return Status::Ok();
  });
}

fs::path SidecarPath(const fs::path& path) {
  return fs::path(path).replace_extension(".json");
}
fs::path PreviewPath(const fs::path& path) {
  return path.parent_path() / (path.stem().string() + "_preview.png");
}

}  // namespace

StatusOr<cv::Mat> ReadImageFile(const fs::path& path, int flags) {
  EnableOpenExr();
  std::error_code ec;
  M23_RETURN_IF_ERROR(CheckExists(path));
  if (!fs::is_regular_file(path, ec)) return InvalidInput(path.string() + ": not a regular file");
  cv::Mat image;
  try {
    image = cv::imread(path.string(), flags);
  } catch (const cv::Exception& e) {
    if (std::string(e.what()).find("CV_IO_MAX_IMAGE_PIXELS") != std::string::npos) {
      return InvalidInput(path.string() +
                          ": the image header claims more than 2^30 pixels (OpenCV's limit); "
                          "corrupt, or not an image this program can hold");
    }
    return InvalidInput(path.string() + ": cannot decode the image: " + e.err);
  } catch (const std::bad_alloc&) {
    return InvalidInput(path.string() + ": the image is too large to decode in this machine's memory");
  }
  if (image.empty()) return InvalidInput(path.string() + ": cannot decode the image (unknown format or corrupt)");
  return image;
}

Status WriteNormalMap(const fs::path& path, const NormalMap& map) {
  if (map.normals.type() != CV_32FC3) return InvalidInput(path.string() + ": normal map must be CV_32FC3");
  if (map.mask.size() != map.normals.size() || map.mask.type() != CV_8UC1) {
    return InvalidInput(path.string() + ": mask must be CV_8UC1 of the normal map's size");
  }
  cv::Mat bgr;  // x goes to the file's R channel
  cv::cvtColor(map.normals, bgr, cv::COLOR_RGB2BGR);
  bgr.setTo(cv::Scalar::all(0), map.mask == 0);
  M23_RETURN_IF_ERROR(ImwriteChecked(path, bgr, {cv::IMWRITE_EXR_TYPE, cv::IMWRITE_EXR_TYPE_FLOAT}));

  cv::Mat preview;
  bgr.convertTo(preview, CV_16UC3, 65535.0 / 2.0, 65535.0 / 2.0);
  preview.setTo(cv::Scalar::all(0), map.mask == 0);
  M23_RETURN_IF_ERROR(ImwriteChecked(PreviewPath(path), preview));

  const Json sidecar = {{"kind", "normal_map"},
                        {"frame", kNormalFrameName},
                        {"channels", "R=x G=y B=z, float32, (0,0,0) where invalid"},
                        {"width", map.normals.cols},
                        {"height", map.normals.rows}};
  return WriteJsonFile(SidecarPath(path), sidecar);
}

StatusOr<NormalMap> ReadNormalMap(const fs::path& path, const fs::path& mask_path) {
  const fs::path sidecar = SidecarPath(path);
  std::error_code ec;
  if (fs::exists(sidecar, ec)) {
    M23_ASSIGN_OR_RETURN(const Json meta, ReadJsonFile(sidecar));
    std::string frame;
    M23_RETURN_IF_ERROR(GetJsonField(meta, "frame", sidecar.string(), &frame));
    if (frame != kNormalFrameName) {
      return InvalidInput(sidecar.string() + ": normal map frame is '" + frame + "', expected '" + kNormalFrameName +
                          "' (convert foreign maps on import)");
    }
  }
  M23_ASSIGN_OR_RETURN(cv::Mat image, ReadImageFile(path, cv::IMREAD_UNCHANGED));
  if (image.type() != CV_32FC3) {
    return InvalidInput(path.string() + ": a normal map must be a 3-channel float image");
  }
  NormalMap map;
  cv::cvtColor(image, map.normals, cv::COLOR_BGR2RGB);
  if (mask_path.empty()) {
    cv::Mat norms;
    std::vector<cv::Mat> channels;
    cv::split(map.normals, channels);
    norms = channels[0].mul(channels[0]) + channels[1].mul(channels[1]) + channels[2].mul(channels[2]);
    map.mask = (norms > 0.25) & (norms == norms);  // NaN compares false
  } else {
    M23_ASSIGN_OR_RETURN(map.mask, ReadMask(mask_path));
    if (map.mask.size() != map.normals.size()) {
      return InvalidInput(mask_path.string() + ": mask is " + std::to_string(map.mask.cols) + "x" +
                          std::to_string(map.mask.rows) + " but the normal map is " + std::to_string(map.normals.cols) +
                          "x" + std::to_string(map.normals.rows));
    }
  }
  map.normals.setTo(cv::Scalar::all(0), map.mask == 0);
  return map;
}

Status WriteFloatImage(const fs::path& path, const cv::Mat& image) {
  if (image.depth() != CV_32F) return InvalidInput(path.string() + ": float image must be CV_32F");
  return ImwriteChecked(path, image, {cv::IMWRITE_EXR_TYPE, cv::IMWRITE_EXR_TYPE_FLOAT});
}

StatusOr<cv::Mat> ReadFloatImage(const fs::path& path) {
  M23_ASSIGN_OR_RETURN(cv::Mat image, ReadImageFile(path, cv::IMREAD_UNCHANGED));
  if (image.depth() != CV_32F) return InvalidInput(path.string() + ": expected a float image");
  return image;
}

Status WriteMask(const fs::path& path, const cv::Mat& mask) {
  if (mask.type() != CV_8UC1) return InvalidInput(path.string() + ": mask must be CV_8UC1");
  cv::Mat binary = mask != 0;
  return ImwriteChecked(path, binary);
}

StatusOr<cv::Mat> ReadMask(const fs::path& path) {
  M23_ASSIGN_OR_RETURN(cv::Mat image, ReadImageFile(path, cv::IMREAD_ANYDEPTH | cv::IMREAD_GRAYSCALE));
  if (image.channels() != 1) return InvalidInput(path.string() + ": a mask must have one channel");
  cv::Mat mask = image != 0;
  return mask;
}

Status WriteImage(const fs::path& path, const cv::Mat& image) {
  return ImwriteChecked(path, image);
}

}  // namespace m23
