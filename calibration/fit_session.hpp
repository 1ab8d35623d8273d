// `ptztrack-calib fit`: pairs.json -> the three pointing models (calibration/pointing_fit), k-fold
// cross-validated on the scene's own data, the simplest within the error budget recommended, the
// calibration file written atomically (versioned, naming the rig) plus report.json and plots:
// residual vectors over the master image, error against master pan/tilt, error against range.
// An existing calibration file is replaced only by a successful fit. docs/calibration.md.
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "calibration/heading.hpp"
#include "calibration/pairs_session.hpp"
#include "calibration/pointing_fit.hpp"

namespace ptz::calibration {

struct FitSessionOptions {
  std::string pairs_file;
  std::string out_dir;
  std::string calibration_file;   // default: <out>/calibration.json
  std::string master_intrinsics;  // optional intrinsics.yaml: prior on the master camera
  double budget_mrad = 0.0;       // 0: 1/10 of the slave's half field of view
  int folds = 3;
  // Scene: "auto" (depth if the triangulated ranges of the pairs span more than a factor 1.5),
  // "plane" (one calibration plane), "depth".
  std::string scene = "auto";
  double baseline_sigma_m = 0.01;    // survey of the slave base (length)
  double slave_base_sigma_m = 0.05;  // survey per axis
  int min_correspondences = 12;
  // Each camera's centre from its gimbal's axes (camera frame, m): the mount drawing's values and
  // their 1-sigma. Tens of metres away and beyond, the pairs see an offset only as offset / range
  // (< 1 mrad for 5 cm at 60 m), less than their own noise, so a looser prior lets the offset
  // wander and trade against the slave's pan zero (docs/calibration.md, "Camera offsets").
  Eigen::Vector3d master_camera_offset_m{0, 0, 0};
  Eigen::Vector3d slave_camera_offset_m{0, 0, 0};
  double camera_offset_sigma_m = 0.02;
  // Prior on each camera's yaw on its mount, about 0 (a machined camera plate: 0.1 deg). On a grid
  // of few tilts the images cannot tell it from the pan zero; this decides their split
  // (docs/calibration.md, "Camera yaw").
  double camera_yaw_sigma_rad = 0.002;
  // Huber loss scales of the rig fits, in sigmas. The probe fit (all pairs, no plane) measures the
  // scene's depth and screens outliers at the library's 3; the fits that make the models use 1:
  // the same few features sit 1 mrad (~10 sigma) off in every session, and at 3 sigma they pulled
  // the slave's pan zero and camera offset, while a 1-sigma probe missed outliers that then
  // dominated the held-out figures (refits of six sessions; docs/calibration.md, "Robust loss").
  double probe_huber_sigmas = 3.0;
  double huber_sigmas = 1.0;
  // Surveyed landmarks sighted by the master (calibration/heading.hpp): the fitted rig is turned
  // into the ENU frame. None here: the landmarks the pairs file holds (`pairs --landmark`); none
  // there either: the world frame is the master base frame (no north).
  std::vector<LandmarkSighting> landmarks;
  void check() const;
};

struct FitSessionResult {
  PointingCalibration calibration;
  nlohmann::json report;
  bool scene_has_depth = false;
};

FitSessionResult run_fit_session(const FitSessionOptions& options);

}  // namespace ptz::calibration
