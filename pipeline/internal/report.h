// report.html of a processing run: an interactive 3D comparison of the coarse and the enhanced
// mesh (three.js, offline, the distance to the truth as vertex colours when the truth is known),
// per view the normal and albedo maps, the calibrated light directions on the sphere, the
// alignment overlay (the coarse mesh's rendered normals over the photometric normals), shaded
// renders of the mesh before and after enhancement, error heatmaps when the truth is known
// (virtual-rig sessions), and each step's metrics.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "core/status.h"

namespace m23 {

struct ReportInputs {
  std::filesystem::path session;
  std::filesystem::path run_dir;    ///< SESSION/processed/<run>: calibrate/, ps/, align/, merge/.
  std::filesystem::path truth_dir;  ///< SESSION/truth, or empty.
  std::string session_id;
  std::string rig_name;
  std::vector<std::string> views;  ///< View names, in index order.
  /// three.js (Debian's libjs-three): `three.min.js` and `examples/js/controls/OrbitControls.js`
  /// are copied from here next to the report for its 3D viewer; without them the report says so.
  std::filesystem::path three_js_dir = "/usr/share/javascript/three";
};

/// Writes `out`/report.html, its images (`out`/img/) and its viewer (`out`/meshes.js, viewer.js,
/// js/). The HTML references everything relatively, so the folder can be copied, opened from disk
/// or served as it is.
Status WriteReport(const ReportInputs& inputs, const std::filesystem::path& out);

}  // namespace m23
