// `ptztrack-calib zoom`: chessboard intrinsics at several zoom encoder steps -> core::ZoomLens
// (monotone cubic in log f, docs/camera-models.md), checked at held-out steps: focal length and
// principal point error and the reprojection RMS of the interpolated model on the held-out views.
// Output: zoom_lens.json, one intrinsics session per step under step_<encoder>/, report.json,
// zoom.png. docs/calibration.md.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "core/zoom_lens.hpp"

namespace ptz::calibration {

struct ZoomSessionOptions {
  std::vector<std::pair<double, std::string>> steps;    // zoom encoder -> folder of views
  std::vector<std::pair<double, std::string>> holdout;  // same, not fitted: the check
  int board_cols = 9, board_rows = 6;
  double square_size = 1.0;
  std::string out_dir;
  void check() const;
};

struct ZoomSessionResult {
  std::shared_ptr<core::ZoomLens> lens;
  nlohmann::json report;
};

ZoomSessionResult run_zoom_session(const ZoomSessionOptions& options);

}  // namespace ptz::calibration
