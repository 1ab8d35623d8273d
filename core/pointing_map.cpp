#include "core/pointing_map.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

#include "core/angles.hpp"
#include "core/gimbal_impl.hpp"

namespace ptz::core {
namespace {

constexpr double kTwoPi = 2.0 * kPi;
// A grid "closes" in pan when count*step is within this of 2*pi.
constexpr double kCloseTolRad = 1e-9;
// Homogeneous results with |w| below this (relative to |y|) map to infinity: invalid.
constexpr double kMinHomogeneousScale = 1e-12;
// Rays meeting the fallback plane at less than this elevation angle (sine) are rejected.
constexpr double kMinGrazingSine = 1e-3;
// Relative range sigma above which the inverse-range correction's series is not trusted (capped).
constexpr double kMaxSeriesRelativeSigma = 0.2;

// Fast slave inverse (point the boresight through a point): Gauss-Newton on the encoder angles
// with the target's normalised image coordinates as the residual, from the offset-corrected
// atan2 guess. Converges in 2-3 steps for offsets of mrad and cm; GimbalKinematics::point_at is
// the (slower, general) fallback for limits, branch flips and non-convergence.
constexpr int kFastInverseMaxSteps = 6;
constexpr double kFastInverseTolRad = 1e-11;
constexpr double kFastInverseDiffStepRad = 1e-7;

bool slave_image_coords(const GimbalOffsetsT<double>& o, const Eigen::Vector3d& p_in_base,
                        double pan, double tilt, Eigen::Vector2d* r) {
  Eigen::Matrix3d rot;
  Eigen::Vector3d t;
  base_from_camera(o, pan, tilt, &rot, &t);
  const Eigen::Vector3d q = rot.transpose() * (p_in_base - t);
  if (!(q.z() > 0.0)) return false;
  *r = q.head<2>() / q.z();
  return true;
}

bool fast_point_at(const GimbalKinematics& g, const Eigen::Vector3d& point_in_world,
                   const JointAngles& current, JointAngles* out) {
  const GimbalOffsetsT<double> o = GimbalOffsetsT<double>::from(g.offsets());
  const Eigen::Vector3d p =
      g.world_from_base().linear().transpose() * (point_in_world - g.world_from_base().translation());
  JointAngles j = nominal_joints(p);
  j.pan_rad += g.offsets().pan_zero_rad;
  j.tilt_rad += g.offsets().tilt_zero_rad;
  for (int step = 0; step < kFastInverseMaxSteps; ++step) {
    Eigen::Vector2d r, rp, rt;
    if (!slave_image_coords(o, p, j.pan_rad, j.tilt_rad, &r)) return false;
    if (r.norm() < kFastInverseTolRad) {
      j.pan_rad = current.pan_rad + angle_diff(j.pan_rad, current.pan_rad);
      const JointLimits& lim = g.limits();
      if (j.tilt_rad < lim.tilt_min_rad || j.tilt_rad > lim.tilt_max_rad) return false;
      if (!lim.pan_continuous && (j.pan_rad < lim.pan_min_rad || j.pan_rad > lim.pan_max_rad)) {
        return false;
      }
      *out = j;
      return true;
    }
    const double h = kFastInverseDiffStepRad;
    if (!slave_image_coords(o, p, j.pan_rad + h, j.tilt_rad, &rp)) return false;
    if (!slave_image_coords(o, p, j.pan_rad, j.tilt_rad + h, &rt)) return false;
    Eigen::Matrix2d jac;
    jac.col(0) = (rp - r) / h;
    jac.col(1) = (rt - r) / h;
    const double det = jac.determinant();
    if (!(std::abs(det) > 1e-12)) return false;
    const Eigen::Vector2d delta = -jac.inverse() * r;
    j.pan_rad += delta.x();
    j.tilt_rad += delta.y();
  }
  return false;
}

PointingResult invalid(PointingStatus status) {
  PointingResult r;
  r.status = status;
  return r;
}

bool finite_query(const PointingQuery& q) {
  if (!std::isfinite(q.master.pan_rad) || !std::isfinite(q.master.tilt_rad)) return false;
  if (!q.master_pixel.allFinite()) return false;
  if (!std::isfinite(q.slave_current.pan_rad) || !std::isfinite(q.slave_current.tilt_rad)) {
    return false;
  }
  if (q.range && (!std::isfinite(q.range->range_m) || !(q.range->range_m > 0.0) ||
                  !std::isfinite(q.range->sigma_m) || q.range->sigma_m < 0.0)) {
    return false;
  }
  return true;
}

void check_nodes(const LutGrid& grid, const std::vector<Eigen::Matrix3d>& nodes, const char* who) {
  grid.check();
  if (nodes.size() != static_cast<size_t>(grid.node_count())) {
    throw std::invalid_argument(std::string(who) + ": " + std::to_string(nodes.size()) +
                                " node homographies for a grid of " +
                                std::to_string(grid.node_count()) + " nodes");
  }
  for (size_t k = 0; k < nodes.size(); ++k) {
    if (!nodes[k].allFinite()) {
      throw std::invalid_argument(std::string(who) + ": node " + std::to_string(k) +
                                  " homography is not finite");
    }
  }
}

}  // namespace

const char* to_string(PointingStatus status) {
  switch (status) {
    case PointingStatus::kOk: return "ok";
    case PointingStatus::kOutsideGrid: return "master joints outside the grid (clamped)";
    case PointingStatus::kInvalidInput: return "invalid input (NaN/Inf or non-positive range)";
    case PointingStatus::kUnprojectFailed: return "master pixel not invertible by the lens model";
    case PointingStatus::kNoPlaneIntersection: return "ray does not meet the plane in front";
    case PointingStatus::kInverseFailed: return "slave gimbal cannot point there";
  }
  return "unknown";
}

const char* to_string(PointingModelKind kind) {
  switch (kind) {
    case PointingModelKind::kHomographyLut: return "HomographyLut";
    case PointingModelKind::kDirectionLut: return "DirectionLut";
    case PointingModelKind::kRigModel: return "RigModel";
  }
  return "unknown";
}

std::optional<PointingModelKind> pointing_model_kind_from_string(std::string_view name) {
  if (name == "HomographyLut") return PointingModelKind::kHomographyLut;
  if (name == "DirectionLut") return PointingModelKind::kDirectionLut;
  if (name == "RigModel") return PointingModelKind::kRigModel;
  return std::nullopt;
}

// ---------------------------------------------------------------------------------------------
// Grid

void LutGrid::check() const {
  auto require = [](bool ok, const std::string& what) {
    if (!ok) throw std::invalid_argument("LutGrid: " + what);
  };
  require(pan_count >= 2 && tilt_count >= 2,
          "needs at least 2x2 nodes, got " + std::to_string(pan_count) + "x" +
              std::to_string(tilt_count));
  require(std::isfinite(pan_min_rad) && std::isfinite(tilt_min_rad), "non-finite origin");
  require(std::isfinite(pan_step_rad) && pan_step_rad > 0.0, "pan_step_rad must be > 0");
  require(std::isfinite(tilt_step_rad) && tilt_step_rad > 0.0, "tilt_step_rad must be > 0");
  require(pan_step_rad * pan_count <= kTwoPi + kCloseTolRad, "pan nodes span more than 360 deg");
  require(tilt_min_rad >= -kPi / 2 - kCloseTolRad &&
              tilt_of(tilt_count - 1) <= kPi / 2 + kCloseTolRad,
          "tilt nodes outside [-90, 90] deg");
}

bool LutGrid::closes_pan() const {
  return std::abs(pan_step_rad * pan_count - kTwoPi) <= kCloseTolRad;
}

LutGrid::Cell LutGrid::locate(const JointAngles& master) const noexcept {
  Cell cell;
  if (!std::isfinite(master.pan_rad) || !std::isfinite(master.tilt_rad)) {
    cell.inside = false;  // node 0 with weight 1; callers reject non-finite input first
    return cell;
  }
  // Pan offset from the first column in [0, 2*pi).
  double rel = master.pan_rad - pan_min_rad;
  rel -= kTwoPi * std::floor(rel / kTwoPi);
  int i0 = 0;
  double fu = 0.0;
  if (closes_pan()) {
    const double u = rel / pan_step_rad;
    i0 = static_cast<int>(std::floor(u));
    fu = u - i0;
    i0 = ((i0 % pan_count) + pan_count) % pan_count;
  } else {
    const double span = pan_step_rad * (pan_count - 1);
    if (rel > span) {
      cell.inside = false;
      // Beyond the last column or before the first one, whichever is nearer (mod 2*pi).
      if (rel - span < kTwoPi - rel) {
        i0 = pan_count - 2;
        fu = 1.0;
      } else {
        i0 = 0;
        fu = 0.0;
      }
    } else {
      const double u = rel / pan_step_rad;
      i0 = std::min(static_cast<int>(std::floor(u)), pan_count - 2);
      fu = u - i0;
    }
  }
  const int i1 = (i0 + 1) % pan_count;
  double v = (master.tilt_rad - tilt_min_rad) / tilt_step_rad;
  if (v < 0.0 || v > tilt_count - 1) {
    cell.inside = false;
    v = std::clamp(v, 0.0, static_cast<double>(tilt_count - 1));
  }
  const int j0 = std::min(static_cast<int>(std::floor(v)), tilt_count - 2);
  const double fv = v - j0;
  cell.node[0] = index(i0, j0);
  cell.node[1] = index(i1, j0);
  cell.node[2] = index(i0, j0 + 1);
  cell.node[3] = index(i1, j0 + 1);
  cell.weight[0] = (1 - fu) * (1 - fv);
  cell.weight[1] = fu * (1 - fv);
  cell.weight[2] = (1 - fu) * fv;
  cell.weight[3] = fu * fv;
  return cell;
}

double LutErrorModel::predicted(const std::optional<RangeEstimate>& range) const noexcept {
  double e2 = on_plane_rms_rad * on_plane_rms_rad;
  if (range && baseline_m > 0.0 && plane_range_m > 0.0) {
    // Parallax between the plane the table was fitted on and the target's range.
    const double parallax = baseline_m * std::abs(1.0 / range->range_m - 1.0 / plane_range_m);
    e2 += parallax * parallax;
  }
  return std::sqrt(e2);
}

Eigen::Matrix3d nominal_base_from_camera(const JointAngles& j) {
  // base_from_head = Rz(-pan) * Rx(tilt); camera axes x = head x, y = -head z, z = head y.
  const double cp = std::cos(j.pan_rad), sp = std::sin(j.pan_rad);
  const double ct = std::cos(j.tilt_rad), st = std::sin(j.tilt_rad);
  Eigen::Matrix3d rz, rx, axes;
  rz << cp, sp, 0, -sp, cp, 0, 0, 0, 1;
  rx << 1, 0, 0, 0, ct, -st, 0, st, ct;
  axes << 1, 0, 0, 0, 0, 1, 0, -1, 0;
  return rz * rx * axes;
}

Eigen::Vector3d nominal_direction(const JointAngles& j) {
  return direction_from_az_el(j.pan_rad, j.tilt_rad);
}

JointAngles nominal_joints(const Eigen::Vector3d& dir) {
  const AzEl ae = az_el_from_direction(dir);
  return {ae.azimuth_rad, ae.elevation_rad};
}

// ---------------------------------------------------------------------------------------------
// HomographyLut

HomographyLut::HomographyLut(const LutGrid& grid, std::vector<Eigen::Matrix3d> nodes,
                             const LutErrorModel& error)
    : grid_(grid), nodes_(std::move(nodes)), error_(error) {
  check_nodes(grid_, nodes_, "HomographyLut");
  for (size_t k = 0; k < nodes_.size(); ++k) {
    if (std::abs(nodes_[k](2, 2) - 1.0) > 1e-12) {
      throw std::invalid_argument("HomographyLut: node " + std::to_string(k) +
                                  " not in gauge h33 = 1");
    }
  }
}

PointingResult HomographyLut::query(const PointingQuery& q) const noexcept {
  if (!finite_query(q)) return invalid(PointingStatus::kInvalidInput);
  const LutGrid::Cell cell = grid_.locate(q.master);
  Eigen::Matrix3d h = Eigen::Matrix3d::Zero();
  for (int k = 0; k < 4; ++k) h += cell.weight[k] * nodes_[static_cast<size_t>(cell.node[k])];
  const Eigen::Vector3d y = h * q.master_pixel.homogeneous();
  if (!(std::abs(y.z()) > kMinHomogeneousScale * y.norm())) {
    return invalid(PointingStatus::kInvalidInput);
  }
  PointingResult r;
  r.slave.pan_rad = wrap_pi(q.master.pan_rad + y.x() / y.z());
  r.slave.tilt_rad = y.y() / y.z();
  r.predicted_error_rad = error_.predicted(q.range);
  r.status = cell.inside ? PointingStatus::kOk : PointingStatus::kOutsideGrid;
  return r;
}

std::size_t HomographyLut::memory_bytes() const {
  return sizeof(*this) + nodes_.size() * sizeof(Eigen::Matrix3d);
}

// ---------------------------------------------------------------------------------------------
// DirectionLut

DirectionLut::DirectionLut(const LutGrid& grid, std::vector<Eigen::Matrix3d> nodes,
                           const LutErrorModel& error, Interpolation interpolation,
                           std::shared_ptr<const CameraModel> master_camera)
    : grid_(grid),
      nodes_(std::move(nodes)),
      error_(error),
      interpolation_(interpolation),
      master_camera_(std::move(master_camera)) {
  check_nodes(grid_, nodes_, "DirectionLut");
}

PointingResult DirectionLut::query(const PointingQuery& q) const noexcept {
  if (!finite_query(q)) return invalid(PointingStatus::kInvalidInput);
  Eigen::Vector3d x;
  if (master_camera_) {
    const UnprojectResult u = master_camera_->unproject(q.master_pixel);
    if (!u.ok()) return invalid(PointingStatus::kUnprojectFailed);
    x = u.dir_in_camera;
  } else {
    x = q.master_pixel.homogeneous();
  }
  const LutGrid::Cell cell = grid_.locate(q.master);
  Eigen::Vector3d d = Eigen::Vector3d::Zero();
  if (interpolation_ == Interpolation::kDirection) {
    for (int k = 0; k < 4; ++k) {
      if (cell.weight[k] == 0.0) continue;
      const Eigen::Vector3d dk = nodes_[static_cast<size_t>(cell.node[k])] * x;
      d += cell.weight[k] * dk.normalized();
    }
  } else {
    Eigen::Matrix3d h = Eigen::Matrix3d::Zero();
    for (int k = 0; k < 4; ++k) h += cell.weight[k] * nodes_[static_cast<size_t>(cell.node[k])];
    d = h * x;
  }
  const double n = d.norm();
  if (!(n > 0.0) || !std::isfinite(n)) return invalid(PointingStatus::kInvalidInput);
  const Eigen::Vector3d dir_in_base = nominal_base_from_camera(q.master) * (d / n);
  PointingResult r;
  r.slave = nominal_joints(dir_in_base);
  r.predicted_error_rad = error_.predicted(q.range);
  r.status = cell.inside ? PointingStatus::kOk : PointingStatus::kOutsideGrid;
  return r;
}

std::size_t DirectionLut::memory_bytes() const {
  return sizeof(*this) + nodes_.size() * sizeof(Eigen::Matrix3d);
}

// ---------------------------------------------------------------------------------------------
// RigModel

RigModel::RigModel(const Rig& rig, std::shared_ptr<const CameraModel> master_camera,
                   const Plane& plane, const RigErrorModel& error)
    : rig_(rig), master_camera_(std::move(master_camera)), plane_(plane), error_(error) {
  if (!master_camera_) throw std::invalid_argument("RigModel: master camera is null");
  if (!plane_.normal.allFinite() || std::abs(plane_.normal.norm() - 1.0) > 1e-9 ||
      !std::isfinite(plane_.offset_m)) {
    throw std::invalid_argument("RigModel: plane normal must be a finite unit vector");
  }
}

bool RigModel::master_ray(const JointAngles& master, const Eigen::Vector2d& pixel,
                          Eigen::Vector3d* origin, Eigen::Vector3d* dir) const noexcept {
  const UnprojectResult u = master_camera_->unproject(pixel);
  if (!u.ok()) return false;
  const Eigen::Isometry3d world_from_camera = rig_.master.world_from_camera(master);
  *origin = world_from_camera.translation();
  *dir = world_from_camera.linear() * u.dir_in_camera;
  return true;
}

namespace {
// The range to point at. The slave's error is linear in the inverse range, so the target is put at
// the minimum-mean-square 1/r among c / range_m. Gaussian in range with relative sigma s:
// c = E[r/r^] / E[(r/r^)^2] = (1 + s^2 + 3 s^4) / (1 + 3 s^2 + 15 s^4) (asymptotic series), i.e.
// about 2 s^2 farther than range_m. Gaussian in inverse range: 1/range_m is already unbiased.
double pointing_range(const RangeEstimate& r) {
  if (r.noise != RangeNoise::kRange || !(r.sigma_m > 0.0)) return r.range_m;
  const double s = std::min(r.sigma_m / r.range_m, kMaxSeriesRelativeSigma);
  const double s2 = s * s;
  return r.range_m * (1.0 + 3.0 * s2 + 15.0 * s2 * s2) / (1.0 + s2 + 3.0 * s2 * s2);
}
}  // namespace

PointingResult RigModel::query(const PointingQuery& q) const noexcept {
  if (!finite_query(q)) return invalid(PointingStatus::kInvalidInput);
  Eigen::Vector3d origin, dir;
  if (!master_ray(q.master, q.master_pixel, &origin, &dir)) {
    return invalid(PointingStatus::kUnprojectFailed);
  }
  Eigen::Vector3d target;
  PointingResult r;
  double e2 = error_.on_plane_rms_rad * error_.on_plane_rms_rad;
  if (q.range) {
    target = origin + pointing_range(*q.range) * dir;
    const Eigen::Vector3d to_slave = rig_.slave.world_from_base().translation() - origin;
    const double baseline_perp = (to_slave - to_slave.dot(dir) * dir).norm();
    const double parallax_sigma =
        baseline_perp * q.range->sigma_m / (q.range->range_m * q.range->range_m);
    e2 += error_.off_plane_rms_rad * error_.off_plane_rms_rad + parallax_sigma * parallax_sigma;
    r.used_range = true;
  } else {
    const double denom = plane_.normal.dot(dir);
    if (!(std::abs(denom) > kMinGrazingSine)) return invalid(PointingStatus::kNoPlaneIntersection);
    const double t = (plane_.offset_m - plane_.normal.dot(origin)) / denom;
    if (!(t > 0.0)) return invalid(PointingStatus::kNoPlaneIntersection);
    target = origin + t * dir;
  }
  JointAngles slave;
  if (!fast_point_at(rig_.slave, target, q.slave_current, &slave)) {
    const InverseResult inv = rig_.slave.point_at(target, q.slave_current);
    if (!inv.ok()) return invalid(PointingStatus::kInverseFailed);
    slave = inv.joints;
  }
  r.slave.pan_rad = wrap_pi(slave.pan_rad);
  r.slave.tilt_rad = slave.tilt_rad;
  r.predicted_error_rad = std::sqrt(e2);
  r.status = PointingStatus::kOk;
  return r;
}

std::size_t RigModel::memory_bytes() const { return sizeof(*this) + sizeof(BrownConradyCamera); }

}  // namespace ptz::core
