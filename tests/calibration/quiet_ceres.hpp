// Included by the calibration test files whose fits make Ceres log a warning for every
// Levenberg-Marquardt step it rejects and retries (routine; ptztrack-calib silences them the same
// way, ptztrack_calib_main.cpp). The flag is process-wide: one include per test binary serves all
// its tests, which assert each fit's outcome; errors still print.
#pragma once

#include <glog/logging.h>

namespace ptz::calibration::test_support {

inline const bool kCeresWarningsSilenced = [] {
  FLAGS_minloglevel = google::GLOG_ERROR;
  return true;
}();

}  // namespace ptz::calibration::test_support
