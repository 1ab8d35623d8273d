// A synthetic dual-PTZ rig with known truth, reproducing the published geometry (1.5 m baseline,
// calibration plane at 150 m, 70 x 70 m area, master 1024x768 px at 5.5 um with f = 33 mm, slave
// f = 100 mm), with the errors real rigs have: master lens distortion, gimbal axis offsets of a
// few cm and mrad, 0.3 px centroid noise, 20-bit encoders, 0.002 deg repeatability, and
// correspondences recorded the published way (slave driven to within 10 px of the target, at most
// 5 correcting bounces). Used by the tests and by `ptztrack-bench pointing`.
//
// Frames: the world is the master gimbal's base frame (x east, y north, z up); the calibration
// plane is y = plane_distance_m (a fronto-parallel wall north of the rig).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <random>
#include <vector>

#include "calibration/correspondence.hpp"
#include "calibration/pointing_fit.hpp"
#include "core/camera.hpp"
#include "core/gimbal.hpp"
#include "core/pointing_map.hpp"

namespace ptz::calibration {

struct SyntheticRigOptions {
  double baseline_m = 1.5;           // slave base east of the master base
  double plane_distance_m = 150.0;
  double area_m = 70.0;              // side of the square calibration area on the plane
  int master_width = 1024, master_height = 768;
  int slave_width = 1024, slave_height = 768;
  double pixel_pitch_m = 5.5e-6;
  double master_focal_m = 0.033;
  double slave_focal_m = 0.100;
  core::BrownConrady master_distortion{-0.3, 0.4, 0.0, 2e-4, -1e-4};
  Eigen::Vector2d master_principal_offset_px{3.0, -2.0};  // from the image centre
  bool offsets = true;               // gimbal offsets on (false: ideal gimbals)
  bool distortion = true;            // master distortion on
  bool noise = true;                 // centroid noise, encoder quantisation, repeatability
  double centroid_sigma_px = 0.3;    // master and slave centroid noise
  int encoder_bits = 20;
  double repeatability_rad = 0.002 * 3.14159265358979323846 / 180.0;
  // Recording: slave driven until the point is within tolerance_px of its centre.
  double tolerance_px = 10.0;
  int max_bounces = 5;
  double initial_pointing_sigma_rad = 3e-3;  // rough first slave command
  double correction_gain = 0.85;             // imperfect px -> angle scale when correcting
  int points_per_node = 9;                   // 3x3 pattern over the master image
  double pattern_margin = 0.1;               // fraction of the image kept free at the border
  double pattern_jitter = 0.03;              // fraction of the image size
  // Master grid of the calibration (and of the evaluation queries): +-range_deg in pan and tilt.
  double grid_half_range_deg = 10.0;
  std::uint64_t seed = 1;
};

struct EvalSample {
  core::PointingQuery query;        // noise-free master joints and pixel; range set if asked
  Eigen::Vector3d target_in_world;  // the true target
  double true_range_m = 0.0;        // from the master camera centre
};

class SyntheticRig {
 public:
  explicit SyntheticRig(const SyntheticRigOptions& options = {});

  const SyntheticRigOptions& options() const { return options_; }
  const core::Rig& truth() const { return truth_; }
  const core::BrownConradyCamera& master_camera() const { return *master_camera_; }
  std::shared_ptr<const core::BrownConradyCamera> master_camera_ptr() const {
    return master_camera_;
  }
  double master_focal_px() const { return options_.master_focal_m / options_.pixel_pitch_m; }
  double slave_focal_px() const { return options_.slave_focal_m / options_.pixel_pitch_m; }
  double slave_ifov_rad() const { return 1.0 / slave_focal_px(); }
  // Half field of view of the slave along its smaller image axis.
  double slave_half_fov_rad() const;

  // Grid of master nodes over +-grid_half_range_deg at `spacing_deg`.
  core::LutGrid grid(double spacing_deg) const;

  // Records points_per_node correspondences at every node of `grid` (master at the node).
  std::vector<Correspondence> record(const core::LutGrid& grid, std::mt19937_64& rng) const;
  // Same for one master position.
  void record_node(const core::JointAngles& master_cmd, std::mt19937_64& rng,
                   std::vector<Correspondence>* out) const;

  // Evaluation targets: master joints uniform in the grid range, pixel uniform over the image,
  // target on the plane along that ray times range_factor. With range_sigma_fraction > 0 the
  // query carries a range estimate with that relative 1-sigma (sampled error, Gaussian in range:
  // RangeNoise::kRange; the reported sigma is that fraction of the measured range).
  std::vector<EvalSample> eval_set(int count, double range_factor, double range_sigma_fraction,
                                   std::mt19937_64& rng) const;

  // Angle between the true slave boresight at `slave` and the true target direction.
  double pointing_error_rad(const core::JointAngles& slave, const Eigen::Vector3d& target) const;

  // Fit options matching this rig (nominal datasheet values, never the truth, except the
  // chessboard prior which is the truth plus a realistic calibration error).
  LutFitOptions lut_fit_options(const core::LutGrid& grid, OffsetUse use) const;
  RigFitOptions rig_fit_options(OffsetUse use, bool chessboard_prior = true) const;

  // The plane point seen by the true master at `pixel` with encoder `joints`.
  bool plane_point(const core::JointAngles& joints, const Eigen::Vector2d& pixel,
                   Eigen::Vector3d* point, double* range_m = nullptr) const;

 private:
  double quantise(double angle_rad) const;
  SyntheticRigOptions options_;
  core::Rig truth_;
  std::shared_ptr<const core::BrownConradyCamera> master_camera_;
};

}  // namespace ptz::calibration
