// `ptztrack-calib check`: on a running rig, re-measures a few correspondences (same measurement as
// `pairs`, slave first pointed by the stored calibration) and reports how far the stored
// calibration now points from them (encoders and mounts drift over months). When the file holds
// reference pairs (`fit` stores nine), those very correspondences are measured again and compared
// with their stored slave angles; else new features are compared with the stored model's
// pointing. Never writes the calibration file. docs/calibration.md.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "calibration/pairs_session.hpp"

namespace ptz::calibration {

struct CheckOptions {
  std::string calibration_file;
  std::string out_dir;
  PairsOptions pairs;  // grid (the nodes are picked from it), tolerances, timeouts
  int nodes = 3;       // master positions visited (spread over the grid)
  int features_per_node = 3;
  double drift_threshold_mrad = 0.5;  // rms above this: "drifted"
  void check() const;
};

struct CheckResult {
  int count = 0;
  double rms_mrad = 0.0, max_mrad = 0.0;
  double first_pointing_offset_px_median =
      0.0;  // how far the stored model's first pointing was off
  bool drifted = false;
  nlohmann::json report;
};

CheckResult run_check_session(RigDevices& devices, const RigNominal& nominal,
                              const CheckOptions& options);

}  // namespace ptz::calibration
