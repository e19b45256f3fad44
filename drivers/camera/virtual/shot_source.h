// Where the virtual camera's images come from: a small interface with two implementations.
//
// The virtual camera (virtual_camlib.cc) asks its ShotSource for the files of one exposure each
// time it captures. A QueueDirSource hands out pre-made files from `<root>/queue/` (the tests);
// a CommandSource runs a command that writes them (the virtual rig renders the scene under the
// LED that is lit at that moment). See docs/camera.md, "Virtual camera".
//
// This header is private to the camlib: it is plain C++ with no libgphoto2 types.
#pragma once

#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

namespace m23::vcam {

/// One exposure's request: the camera settings in force, by widget name, and a shot number.
struct ShotRequest {
  std::map<std::string, std::string> settings;  ///< e.g. {"iso": "100", "imageformat": "RAW + JPEG"}.
  int shot_number = 0;                          ///< 1-based count of exposures of this camera.
  bool want_raw = true;                         ///< Whether the image format asks for a RAW file.
  bool want_jpeg = true;                        ///< Whether it asks for a JPEG file.
  /// A live-view frame (capture_preview): one JPEG, taken from no queue, stored on no card.
  bool preview = false;
};

/// The files of one exposure, as paths the camera may move onto its card.
struct Shot {
  std::vector<std::filesystem::path> files;  ///< RAW first when present, then JPEG.
};

/// A provider of exposures. Next() returns false with `*error` set when no shot can be made.
class ShotSource {
 public:
  virtual ~ShotSource() = default;
  virtual bool Next(const ShotRequest& request, const std::filesystem::path& scratch_dir, Shot* shot,
                    std::string* error) = 0;
};

/// Takes the files of the lexicographically first stem in `queue_dir` (e.g. 0001.dng and
/// 0001.jpg), keeping those the image format asks for and removing the others. With an empty
/// queue, and for every preview (which leaves the queue alone), the shot is the test chart
/// (test_chart.h) as one JPEG, whatever the image format: there is no RAW of the chart.
std::unique_ptr<ShotSource> MakeQueueDirSource(std::filesystem::path queue_dir);

/// Runs `command` through /bin/sh with the request in the environment (M23_VCAM_OUT,
/// M23_VCAM_SHOT, M23_VCAM_RAW, M23_VCAM_JPEG, M23_VCAM_PREVIEW (1 for a preview, which asks for
/// a JPEG only) and M23_VCAM_<WIDGET> for each setting); the command writes the shot's files into
/// M23_VCAM_OUT and exits 0.
std::unique_ptr<ShotSource> MakeCommandSource(std::string command);

/// Whether a file name has a RAW extension (dng, cr2, cr3, nef, arw, raf, orf, rw2, pef).
bool IsRawName(const std::filesystem::path& name);

}  // namespace m23::vcam
