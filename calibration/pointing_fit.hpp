// Fitting the three pointing maps (core/pointing_map.hpp) from master/slave correspondences,
// cross-validating them on the scene's own data and recommending the simplest one within budget.
// See docs/pointing-map.md.
#pragma once

#include <Eigen/Core>
#include <array>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "calibration/correspondence.hpp"
#include "calibration/homography_dlt.hpp"
#include "core/camera.hpp"
#include "core/gimbal.hpp"
#include "core/pointing_map.hpp"

namespace ptz::calibration {

// ---- Look-up tables ------------------------------------------------------------------------

struct LutFitOptions {
  core::LutGrid grid;
  // A correspondence belongs to the node whose (pan, tilt) is within this of its master angles.
  double node_tolerance_rad = 0.05 * 3.14159265358979323846 / 180.0;
  DltOptions dlt = default_dlt();
  OffsetUse offset_use = OffsetUse::kFold;
  double slave_focal_px = 0.0;  // required for OffsetUse::kFold
  // For the tables' own error prediction from a range (0 = unknown).
  double baseline_m = 0.0;
  double plane_range_m = 0.0;
  // DirectionLut only: undistort master pixels with this model before the homography (e.g. from
  // a chessboard calibration). Null: raw pixels.
  std::shared_ptr<const core::CameraModel> master_camera;
  core::DirectionLut::Interpolation interpolation = core::DirectionLut::Interpolation::kDirection;
  void check() const;  // throws std::invalid_argument naming the field

  // DLT thresholds for master pixels -> angles: points must spread over >= 20 px and >= 0.1 mrad.
  static DltOptions default_dlt() {
    DltOptions o;
    o.min_src_spread = 20.0;
    o.min_dst_spread = 1e-4;
    o.collinear_axis_ratio = 0.02;
    return o;
  }
};

template <typename Map>
struct FitResult {
  std::shared_ptr<Map> map;  // null when the fit failed
  std::string error;         // why it failed, naming the node / correspondence; empty when ok
  double fit_ms = 0.0;
  bool ok() const { return map != nullptr; }
};

FitResult<core::HomographyLut> fit_homography_lut(std::span<const Correspondence> data,
                                                  const LutFitOptions& options);
FitResult<core::DirectionLut> fit_direction_lut(std::span<const Correspondence> data,
                                                const LutFitOptions& options);

// Node (i, j) of each correspondence, or an error naming the first one that is off the grid.
struct NodeAssignment {
  std::vector<int> node_of;  // per correspondence: grid index
  std::string error;
};
NodeAssignment assign_nodes(std::span<const Correspondence> data, const core::LutGrid& grid,
                            double tolerance_rad);
// "node [i=2, j=3] (pan 5.00 deg, tilt -5.00 deg)"
std::string node_name(const core::LutGrid& grid, int index);

// ---- Rig model -----------------------------------------------------------------------------

// Prior on the master intrinsics, e.g. from a chessboard calibration (1-sigma per parameter).
struct IntrinsicsPrior {
  core::Pinhole pinhole;
  core::BrownConrady distortion;
  double focal_sigma_px = 1.0;
  double principal_point_sigma_px = 1.0;
  double distortion_sigma = 1e-3;  // k1, k2, p1, p2 (dimensionless)
};

// The calibration plane's orientation relative to an axis of the fit's world frame (the master
// gimbal's base: +z along the master's pan axis, so "up" assumes a levelled master base).
struct PlaneOrientationPrior {
  enum class Relation {
    kPerpendicular,  // normal perpendicular to `axis`: a vertical wall (axis = up)
    kParallel,       // normal parallel to `axis`: level ground (axis = up)
  };
  Relation relation = Relation::kPerpendicular;
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
  // 1-sigma of the angle between the plane and that orientation: the wall's plumb (or the
  // ground's slope) plus the master base's levelling error. Default: 1 deg.
  double sigma_rad = 0.0175;
};

// A surveyed point (ENU from the master's pan/tilt axis intersection, metres) sighted by both
// gimbals: the master pixel at its encoder angles, and the slave centred on it.
struct SurveyedPoint {
  Correspondence sighting;
  Eigen::Vector3d enu_m = Eigen::Vector3d::Zero();
};

struct RigFitOptions {
  // Nominal master camera (datasheet focal length, centred principal point, zero distortion):
  // the starting point, and the image size.
  int master_width = 0, master_height = 0;
  core::Pinhole master_pinhole_guess;
  std::optional<IntrinsicsPrior> intrinsics_prior;
  // Slave gimbal base position in the master base frame (survey), and the baseline's 1-sigma.
  Eigen::Vector3d slave_base_guess_m{1.5, 0, 0};
  double baseline_m = 1.5;
  double baseline_sigma_m = 0.01;
  double slave_base_sigma_m = 0.2;  // per-axis prior on the slave base position
  // Measurement 1-sigmas used to weight the residuals.
  double master_pixel_sigma_px = 0.5;
  double slave_angle_sigma_rad = 1e-4;
  // Points are softly tied to one calibration plane (real ground is not flat).
  double plane_sigma_m = 0.5;
  // Priors on the unknown gimbal offsets: angles zero-mean; camera centre offsets from the tilt
  // axis centred on the mechanical drawing's values. A calibration whose points all lie at one
  // depth cannot tell a translation across the line of sight from a rotation
  // (docs/pointing-map.md), so the slave base survey and these drawings set the off-plane accuracy.
  double offset_angle_sigma_rad = 0.01;
  // The camera's yaw on its mount: only a spread of tilts tells it from the pan zero (they differ
  // through 1 - cos(tilt)), so without one this prior decides their split.
  double camera_yaw_sigma_rad = 0.01;
  double offset_position_sigma_m = 0.05;
  Eigen::Vector3d master_camera_offset_guess_m{0, 0, 0};
  Eigen::Vector3d slave_camera_offset_guess_m{0, 0, 0};
  // Huber loss scale, in sigmas.
  double huber_sigmas = 3.0;
  // Tie the points to one calibration plane (plane_sigma_m). Off for scenes with depth (ground,
  // buildings, trees): points are then free along their rays, fixed by the slave ray.
  bool plane_residuals = true;
  // Fit tangential distortion p1, p2 (else fixed at the prior/zero).
  bool fit_tangential = false;
  OffsetUse offset_use = OffsetUse::kFold;
  double slave_focal_px = 0.0;  // required for OffsetUse::kFold (also the slave-image residual)
  // Below these spans of master joint angles the gimbal offsets are unobservable: rejected.
  double min_master_pan_span_rad = 0.035;   // 2 deg
  double min_master_tilt_span_rad = 0.035;  // 2 deg
  int min_points = 12;
  int max_iterations = 100;
  // Measured distance of the calibration plane from the master (e.g. laser rangefinder). Points at
  // a single depth cannot fix the depth scale (a constant parallax looks like a base rotation), so
  // without this or far correspondences the model is exact on the plane but not off it.
  std::optional<double> plane_distance_prior_m;
  double plane_distance_sigma_m = 0.5;
  // Known orientation of the calibration plane. Points at one depth leave the plane's tilt about
  // the baseline free: it trades against the slave's tilt-axis skew (and base roll), which is
  // exact on the plane and wrong off it (docs/pointing-map.md, "plane-tilt degeneracy"). A rig
  // owner knows what the plane is: a building wall is vertical (plumb to a few mrad), flat ground
  // is level. Off (nullopt) by default: the fit then leaves the orientation to the data.
  std::optional<PlaneOrientationPrior> plane_orientation_prior;
  // Plane used by the model when no range is given; default: the fitted calibration plane.
  // With surveyed points it is taken as given in ENU (level ground), else in the fit's frame.
  std::optional<core::Plane> ground_plane;
  // Surveyed points sighted by both gimbals: each adds its two sightings and ties its point to
  // the survey (survey_sigma_m per axis) through a free rotation of the fit's frame into ENU.
  // Far features leave the slave's rotation, position and camera offsets to the depths they
  // trade with; a surveyed point has no free depth. With them the model comes out in ENU (both
  // bases rotated by the fitted rotation); without, in the master base frame.
  std::vector<SurveyedPoint> surveyed_points;
  double survey_sigma_m = 0.005;
  // Also compute RigFitResult::sigmas (after the solve, not counted in fit_ms; calibrate_pointing
  // computes them for its fit on all data only).
  bool parameter_sigmas = false;
  void check() const;
};

// 1-sigma of the fitted rig parameters: Ceres' covariance of the solution (the inverse of
// J^T J, priors included), scaled by the a-posteriori variance factor. Gauge-fixed and held
// parameters are 0. Axes: the fit's frame; rotations in rad about its x, y, z (ENU with surveyed
// points). See docs/calibration.md, "What the data determine".
struct RigParameterSigmas {
  std::string error;             // why they could not be computed; empty when computed
  double variance_factor = 0.0;  // 2 x final cost / (residuals - free parameters)
  core::Pinhole master_pinhole;  // fx, fy, cx, cy (skew not fitted: 0)
  core::BrownConrady master_distortion;
  core::GimbalOffsets master_offsets, slave_offsets;
  Eigen::Vector3d slave_base_position_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d slave_base_rotation_rad = Eigen::Vector3d::Zero();  // of world_from_slave_base
  // ENU from the fit's frame (surveyed points only): its z is the master's heading, the pan
  // zero in ENU.
  Eigen::Vector3d world_rotation_rad = Eigen::Vector3d::Zero();
  // The slave base's heading in ENU (surveyed points only): that rotation's z and the base's.
  double slave_heading_rad = 0.0;
  // Correlation coefficients of the parameters that share an effect on the image.
  double corr_cy_master_tilt_zero = 0.0;
  double corr_cx_master_camera_yaw = 0.0;
  double corr_master_camera_yaw_heading = 0.0;  // surveyed points only
  // Parameters whose sigma is >= 0.8 x their prior's: set by the prior, not by the data.
  std::vector<std::string> set_by_prior;
};

struct RigFitResult : FitResult<core::RigModel> {
  double rms_master_px = 0.0;  // weighted-fit residuals at the solution
  double rms_slave_rad = 0.0;
  int iterations = 0;
  std::string solver_report;  // Ceres' brief report
  // The start the solution came from ("plain" or "staged", rig_fit.cpp) and both final costs.
  std::string start;
  std::array<double, 2> start_costs{};
  // ENU from the fit's frame (identity without surveyed points) and each surveyed point's
  // distance from its fitted point (m).
  Eigen::Matrix3d world_from_fit = Eigen::Matrix3d::Identity();
  std::vector<double> survey_residuals_m;
  std::optional<RigParameterSigmas> sigmas;  // with RigFitOptions::parameter_sigmas
};

RigFitResult fit_rig_model(std::span<const Correspondence> data, const RigFitOptions& options);

// ---- Evaluation, cross-validation, selection -----------------------------------------------

// Angle between where the map points the slave (nominal kinematics) and where the correspondence
// says it should have pointed (centred slave joints). Queries without range (on the plane).
struct ResidualStats {
  double rms_rad = 0.0, max_rad = 0.0;
  int count = 0, failed = 0;
};
// `ranges_m` (optional, one per correspondence, <= 0: none): query with that range instead of the
// plane (scenes with depth, see SelectionOptions::evaluate_with_range).
ResidualStats evaluate_on_correspondences(const core::PointingMap& map,
                                          std::span<const Correspondence> data,
                                          double slave_focal_px, OffsetUse use,
                                          std::span<const double> ranges_m = {});

struct ModelCandidate {
  core::PointingModelKind kind;
  bool fitted = false;
  std::string error;       // fit failure (full data) or a fold failure
  ResidualStats training;  // fitted on all data, evaluated on all data
  ResidualStats held_out;  // k-fold cross-validated
  double fit_ms = 0.0;
  std::size_t memory_bytes = 0;
  bool within_budget = false;
};

struct SelectionOptions {
  int folds = 3;
  // Error budget; default 1/10 of the slave's half field of view (smaller image axis).
  double budget_rad = 0.0;
  double slave_half_fov_rad = 0.0;  // used when budget_rad == 0
  double budget_fraction_of_half_fov = 0.1;
  // Scenes with depth (not one plane): evaluate every model with each correspondence's range, as
  // the daemon's triangulation measures it (master ray and centred slave ray triangulated with the
  // RigModel fitted on all data), instead of intersecting the calibration plane. The LUTs ignore
  // ranges, so only the RigModel's figures change. Off: the plane (docs/pointing-map.md).
  bool evaluate_with_range = false;
  double budget() const {
    return budget_rad > 0.0 ? budget_rad : budget_fraction_of_half_fov * slave_half_fov_rad;
  }
  void check() const;
};

struct CalibrationReport {
  std::vector<ModelCandidate> candidates;  // HomographyLut, DirectionLut, RigModel (simplest first)
  core::PointingModelKind recommended = core::PointingModelKind::kRigModel;
  bool recommended_within_budget = false;
  double budget_rad = 0.0;
  int correspondences = 0;
  std::string reason;                            // why this model
  // Of the RigModel fitted on all data, with RigFitOptions::parameter_sigmas.
  std::optional<RigParameterSigmas> rig_sigmas;
};

struct PointingCalibration {
  // Which rig this calibration belongs to, when and from what (written into the file's "rig"
  // object when rig_name is not empty).
  std::string rig_name, created_utc, source;
  std::shared_ptr<core::HomographyLut> homography_lut;
  std::shared_ptr<core::DirectionLut> direction_lut;
  std::shared_ptr<core::RigModel> rig_model;
  CalibrationReport report;
  // A few measured correspondences (master encoder angles, pixel, slave angles with the point
  // centred) kept for `check`: re-measured later, they show drift without any depth assumption.
  std::vector<Correspondence> reference_pairs;
  const core::PointingMap* selected() const;
};

// Cross-validation folds (0..folds-1): correspondences dealt round-robin within each node of
// `grid`, so every node keeps training points. The LUTs fit each node alone and use these.
std::vector<int> cross_validation_folds(std::span<const Correspondence> data,
                                        const core::LutGrid& grid, double node_tolerance_rad,
                                        int folds);
// The RigModel's folds (it fits one point per id): `folds` with every correspondence that sees one
// world point (point_id >= 0) in the fold of the first of them, so a held-out point has no
// observation in training.
std::vector<int> folds_by_point(std::span<const Correspondence> data, std::vector<int> folds);

// Fits every model on all the data, cross-validates each with `folds` folds
// (cross_validation_folds; folds_by_point for the RigModel), and recommends the simplest whose
// held-out RMS is within budget (else the one with the lowest held-out RMS).
PointingCalibration calibrate_pointing(std::span<const Correspondence> data,
                                       const LutFitOptions& lut_options,
                                       const RigFitOptions& rig_options,
                                       const SelectionOptions& selection);

}  // namespace ptz::calibration
