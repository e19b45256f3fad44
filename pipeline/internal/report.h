// report.html of a processing run: per view the normal and albedo maps, the calibrated light
// directions on the sphere, the alignment overlay (the coarse mesh's rendered normals over the
// photometric normals), shaded renders of the mesh before and after enhancement, error heatmaps
// when the truth is known (virtual-rig sessions), and each step's metrics.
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
};

/// Writes `out`/report.html and its images (`out`/img/). The HTML references images relatively,
/// so the folder can be copied or served as it is.
Status WriteReport(const ReportInputs& inputs, const std::filesystem::path& out);

}  // namespace m23
