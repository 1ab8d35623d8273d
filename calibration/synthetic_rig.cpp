#include "calibration/synthetic_rig.hpp"

#include <Eigen/Geometry>
#include <cmath>

#include "core/angles.hpp"

namespace ptz::calibration {
namespace {

// Offsets "of a few cm and mrad" (truth; the estimators start from zero).
core::GimbalOffsets master_truth_offsets() {
  core::GimbalOffsets o;
  o.pan_zero_rad = 2.0e-3;
  o.tilt_zero_rad = -1.5e-3;
  o.pan_axis_tilt_x_rad = 1.0e-3;
  o.pan_axis_tilt_y_rad = -0.7e-3;
  o.tilt_axis_skew_rad = 0.8e-3;
  o.camera_offset_m = {0.03, 0.05, 0.04};
  o.camera_roll_rad = 2.0e-3;
  o.camera_pitch_rad = 1.0e-3;
  o.camera_yaw_rad = -1.5e-3;
  return o;
}

core::GimbalOffsets slave_truth_offsets() {
  core::GimbalOffsets o;
  o.pan_zero_rad = -3.0e-3;
  o.tilt_zero_rad = 2.5e-3;
  o.pan_axis_tilt_x_rad = 0.5e-3;
  o.pan_axis_tilt_y_rad = -1.2e-3;
  o.tilt_axis_skew_rad = -1.0e-3;
  o.camera_offset_m = {-0.02, 0.08, 0.03};
  o.camera_roll_rad = 1.0e-3;
  o.camera_pitch_rad = -1.0e-3;
  o.camera_yaw_rad = 2.0e-3;
  return o;
}

// Slave base: east of the master, a few cm off in height and depth, yawed 3 mrad.
constexpr double kSlaveBaseHeightM = 0.04;
constexpr double kSlaveBaseDepthM = -0.03;
constexpr double kSlaveBaseYawRad = 3.0e-3;
// Chessboard-calibration error of the intrinsics prior (px and dimensionless).
constexpr double kChessboardFocalErrorPx = 2.0;
constexpr double kChessboardPrincipalErrorPx = 0.8;
constexpr double kChessboardK1Error = 0.004;
// Survey of the slave base and mechanical drawings of the camera offsets: truth plus these errors,
// with a 1-sigma of kSurveySigmaM.
const Eigen::Vector3d kSlaveBaseSurveyErrorM{0.006, -0.008, 0.005};
const Eigen::Vector3d kMasterDrawingErrorM{-0.004, 0.006, 0.003};
const Eigen::Vector3d kSlaveDrawingErrorM{0.005, -0.006, -0.004};
constexpr double kSurveySigmaM = 0.01;
// Rangefinder distance to the calibration plane: error and 1-sigma.
constexpr double kPlaneRangefinderErrorM = 0.3;
constexpr double kPlaneRangefinderSigmaM = 0.5;

}  // namespace

SyntheticRig::SyntheticRig(const SyntheticRigOptions& options) : options_(options) {
  const double f = master_focal_px();
  core::Pinhole ph;
  ph.fx = ph.fy = f;
  ph.cx = 0.5 * (options_.master_width - 1) + options_.master_principal_offset_px.x();
  ph.cy = 0.5 * (options_.master_height - 1) + options_.master_principal_offset_px.y();
  const core::BrownConrady dist = options_.distortion ? options_.master_distortion : core::BrownConrady{};
  master_camera_ = std::make_shared<core::BrownConradyCamera>(options_.master_width,
                                                              options_.master_height, ph, dist);
  const core::GimbalOffsets mo = options_.offsets ? master_truth_offsets() : core::GimbalOffsets{};
  const core::GimbalOffsets so = options_.offsets ? slave_truth_offsets() : core::GimbalOffsets{};
  Eigen::Isometry3d world_from_slave_base = Eigen::Isometry3d::Identity();
  world_from_slave_base.translation() =
      options_.offsets ? Eigen::Vector3d(options_.baseline_m, kSlaveBaseDepthM, kSlaveBaseHeightM)
                       : Eigen::Vector3d(options_.baseline_m, 0, 0);
  if (options_.offsets) {
    world_from_slave_base.linear() =
        Eigen::AngleAxisd(-kSlaveBaseYawRad, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  }
  truth_.master = core::GimbalKinematics(Eigen::Isometry3d::Identity(), mo);
  truth_.slave = core::GimbalKinematics(world_from_slave_base, so);
}

double SyntheticRig::slave_half_fov_rad() const {
  const int n = std::min(options_.slave_width, options_.slave_height);
  return std::atan(0.5 * n / slave_focal_px());
}

core::LutGrid SyntheticRig::grid(double spacing_deg) const {
  core::LutGrid g;
  const int count = static_cast<int>(std::lround(2.0 * options_.grid_half_range_deg / spacing_deg)) + 1;
  g.pan_min_rad = g.tilt_min_rad = core::deg_to_rad(-options_.grid_half_range_deg);
  g.pan_step_rad = g.tilt_step_rad = core::deg_to_rad(spacing_deg);
  g.pan_count = g.tilt_count = count;
  return g;
}

double SyntheticRig::quantise(double angle_rad) const {
  if (!options_.noise || options_.encoder_bits <= 0) return angle_rad;
  const double lsb = 2.0 * core::kPi / std::ldexp(1.0, options_.encoder_bits);
  return std::round(angle_rad / lsb) * lsb;
}

bool SyntheticRig::plane_point(const core::JointAngles& joints, const Eigen::Vector2d& pixel,
                               Eigen::Vector3d* point, double* range_m) const {
  const core::UnprojectResult u = master_camera_->unproject(pixel);
  if (!u.ok()) return false;
  const Eigen::Isometry3d pose = truth_.master.world_from_camera(joints);
  const Eigen::Vector3d d = pose.linear() * u.dir_in_camera;
  if (!(d.y() > 0.0)) return false;
  const double t = (options_.plane_distance_m - pose.translation().y()) / d.y();
  *point = pose.translation() + t * d;
  if (range_m) *range_m = t;
  return true;
}

void SyntheticRig::record_node(const core::JointAngles& master_cmd, std::mt19937_64& rng,
                               std::vector<Correspondence>* out) const {
  std::normal_distribution<double> gauss(0.0, 1.0);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  const bool noisy = options_.noise;
  const double rep = noisy ? options_.repeatability_rad : 0.0;
  const double centroid = noisy ? options_.centroid_sigma_px : 0.0;
  const int w = options_.master_width, h = options_.master_height;
  // The master stops at the node; its encoder reads where it is, the optics sit `rep` away.
  core::JointAngles master_read{quantise(master_cmd.pan_rad), quantise(master_cmd.tilt_rad)};
  const core::JointAngles master_true{master_read.pan_rad + rep * gauss(rng),
                                      master_read.tilt_rad + rep * gauss(rng)};
  const double fs = slave_focal_px();
  const Eigen::Vector2d slave_centre(0.5 * (options_.slave_width - 1),
                                     0.5 * (options_.slave_height - 1));
  const int side = static_cast<int>(std::lround(std::sqrt(options_.points_per_node)));
  for (int k = 0; k < options_.points_per_node; ++k) {
    const int a = k % side, b = (k / side) % side;
    const double fu = options_.pattern_margin +
                      (1.0 - 2.0 * options_.pattern_margin) * (side > 1 ? a / (side - 1.0) : 0.5);
    const double fv = options_.pattern_margin +
                      (1.0 - 2.0 * options_.pattern_margin) * (side > 1 ? b / (side - 1.0) : 0.5);
    const Eigen::Vector2d pixel((fu + options_.pattern_jitter * uni(rng)) * (w - 1),
                                (fv + options_.pattern_jitter * uni(rng)) * (h - 1));
    Eigen::Vector3d x;
    if (!plane_point(master_true, pixel, &x)) continue;
    Correspondence c;
    c.master = master_read;
    c.master_pixel = pixel + centroid * Eigen::Vector2d(gauss(rng), gauss(rng));
    // Slave: a rough first command, then bounces until the point is within tolerance.
    const core::InverseResult aim = truth_.slave.point_at(x, {0.0, 0.0});
    core::JointAngles cmd{aim.joints.pan_rad + options_.initial_pointing_sigma_rad * gauss(rng),
                          aim.joints.tilt_rad + options_.initial_pointing_sigma_rad * gauss(rng)};
    core::JointAngles read;
    Eigen::Vector2d offset;
    for (int bounce = 0;; ++bounce) {
      read = {quantise(cmd.pan_rad), quantise(cmd.tilt_rad)};
      const core::JointAngles slave_true{read.pan_rad + rep * gauss(rng),
                                         read.tilt_rad + rep * gauss(rng)};
      const Eigen::Vector3d xc = truth_.slave.world_from_camera(slave_true).inverse() * x;
      offset = fs * xc.head<2>() / xc.z() + centroid * Eigen::Vector2d(gauss(rng), gauss(rng));
      if (offset.norm() <= options_.tolerance_px || bounce >= options_.max_bounces) break;
      // Correct with the nominal kinematics and an imperfect gain.
      const core::JointAngles want = core::nominal_joints(
          core::nominal_base_from_camera(read) * Eigen::Vector3d(offset.x() / fs, offset.y() / fs, 1));
      cmd.pan_rad = read.pan_rad + options_.correction_gain * core::angle_diff(want.pan_rad, read.pan_rad);
      cmd.tilt_rad = read.tilt_rad + options_.correction_gain * (want.tilt_rad - read.tilt_rad);
    }
    (void)slave_centre;
    c.slave = read;
    c.slave_offset_px = offset;
    out->push_back(c);
  }
}

std::vector<Correspondence> SyntheticRig::record(const core::LutGrid& grid,
                                                 std::mt19937_64& rng) const {
  std::vector<Correspondence> out;
  out.reserve(static_cast<size_t>(grid.node_count() * options_.points_per_node));
  for (int j = 0; j < grid.tilt_count; ++j) {
    for (int i = 0; i < grid.pan_count; ++i) {
      record_node({grid.pan_of(i), grid.tilt_of(j)}, rng, &out);
    }
  }
  return out;
}

std::vector<EvalSample> SyntheticRig::eval_set(int count, double range_factor,
                                               double range_sigma_fraction,
                                               std::mt19937_64& rng) const {
  std::uniform_real_distribution<double> ang(core::deg_to_rad(-options_.grid_half_range_deg),
                                             core::deg_to_rad(options_.grid_half_range_deg));
  std::uniform_real_distribution<double> uu(0.0, options_.master_width - 1.0);
  std::uniform_real_distribution<double> vv(0.0, options_.master_height - 1.0);
  std::normal_distribution<double> gauss(0.0, 1.0);
  std::vector<EvalSample> out;
  out.reserve(static_cast<size_t>(count));
  while (static_cast<int>(out.size()) < count) {
    EvalSample s;
    s.query.master = {ang(rng), ang(rng)};
    s.query.master_pixel = {uu(rng), vv(rng)};
    Eigen::Vector3d x;
    double t = 0.0;
    if (!plane_point(s.query.master, s.query.master_pixel, &x, &t)) continue;
    const Eigen::Vector3d origin = truth_.master.world_from_camera(s.query.master).translation();
    s.true_range_m = range_factor * t;
    s.target_in_world = origin + range_factor * (x - origin);
    if (range_sigma_fraction > 0.0) {
      // A rangefinder's "+-5 %": Gaussian in range, and the sigma it reports is 5 % of what it
      // measured (5 % of the true range would hand the query the truth).
      const double measured = s.true_range_m * (1.0 + range_sigma_fraction * gauss(rng));
      if (!(measured > 0.0)) continue;
      s.query.range =
          core::RangeEstimate{measured, range_sigma_fraction * measured, core::RangeNoise::kRange};
    }
    s.query.slave_current = {0.0, 0.0};
    out.push_back(s);
  }
  return out;
}

double SyntheticRig::pointing_error_rad(const core::JointAngles& slave,
                                        const Eigen::Vector3d& target) const {
  const Eigen::Isometry3d pose = truth_.slave.world_from_camera(slave);
  return core::angle_between(pose.linear().col(2), target - pose.translation());
}

LutFitOptions SyntheticRig::lut_fit_options(const core::LutGrid& grid, OffsetUse use) const {
  LutFitOptions o;
  o.grid = grid;
  o.offset_use = use;
  o.slave_focal_px = slave_focal_px();
  o.baseline_m = options_.baseline_m;
  o.plane_range_m = options_.plane_distance_m;
  return o;
}

RigFitOptions SyntheticRig::rig_fit_options(OffsetUse use, bool chessboard_prior) const {
  RigFitOptions o;
  o.master_width = options_.master_width;
  o.master_height = options_.master_height;
  o.master_pinhole_guess.fx = o.master_pinhole_guess.fy = master_focal_px();
  o.master_pinhole_guess.cx = 0.5 * (options_.master_width - 1);
  o.master_pinhole_guess.cy = 0.5 * (options_.master_height - 1);
  if (chessboard_prior) {
    IntrinsicsPrior p;
    p.pinhole = master_camera_->pinhole();
    p.pinhole.fx += kChessboardFocalErrorPx;
    p.pinhole.fy -= kChessboardFocalErrorPx;
    p.pinhole.cx += kChessboardPrincipalErrorPx;
    p.pinhole.cy -= kChessboardPrincipalErrorPx;
    p.distortion = master_camera_->distortion();
    p.distortion.k1 += kChessboardK1Error;
    p.focal_sigma_px = 2.0 * kChessboardFocalErrorPx;
    p.principal_point_sigma_px = 2.0 * kChessboardPrincipalErrorPx;
    p.distortion_sigma = 2.0 * kChessboardK1Error;
    o.intrinsics_prior = p;
  }
  o.slave_base_guess_m = truth_.slave.world_from_base().translation() + kSlaveBaseSurveyErrorM;
  o.baseline_m = o.slave_base_guess_m.norm();
  o.baseline_sigma_m = o.slave_base_sigma_m = kSurveySigmaM;
  o.master_camera_offset_guess_m = truth_.master.offsets().camera_offset_m + kMasterDrawingErrorM;
  o.slave_camera_offset_guess_m = truth_.slave.offsets().camera_offset_m + kSlaveDrawingErrorM;
  o.offset_position_sigma_m = kSurveySigmaM;
  o.plane_distance_prior_m = options_.plane_distance_m + kPlaneRangefinderErrorM;
  o.plane_distance_sigma_m = kPlaneRangefinderSigmaM;
  // The calibration plane is a building wall: vertical, which its owner knows without a survey.
  // The default 1 deg covers a wall's plumb and the master base's levelling error (the fit's
  // "up" is the master's pan axis: 1.2 mrad off here).
  o.plane_orientation_prior = PlaneOrientationPrior{};
  o.master_pixel_sigma_px = std::max(0.1, options_.noise ? options_.centroid_sigma_px : 0.1);
  o.slave_angle_sigma_rad = use == OffsetUse::kFold ? 5e-5 : 3e-4;
  o.offset_use = use;
  o.slave_focal_px = slave_focal_px();
  return o;
}

}  // namespace ptz::calibration
