#include "core/gimbal.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "core/angles.hpp"
#include "core/gimbal_impl.hpp"

namespace ptz::core {
namespace {

// Directions closer than this to the pan axis have no defined pan: the current pan is kept (the
// pointing error this leaves is at most this angle).
constexpr double kPanSingularityRad = 1e-6;
// Gauss-Newton on the joint angles: stop when the step is below this, give up after kMaxSteps.
constexpr double kJointStepToleranceRad = 1e-14;
constexpr int kMaxNewtonSteps = 20;
// A solution whose boresight misses the requested direction by more than this did not converge.
constexpr double kConvergedPointingRad = 1e-9;
// point_at: fixed-point iterations over the camera-centre position.
constexpr int kMaxPointAtIterations = 30;
constexpr double kPointAtToleranceM = 1e-12;

bool finite(const Eigen::Vector3d& v) { return v.allFinite(); }

// The joint-independent part of the inverse problem, computed once per point_along/point_at:
// with m' = Ry(-s) m (m the boresight in the head frame) and A = Ry(s), the boresight in the
// pan-axis frame is f(pan, tilt) = Rz(-pan) A Rx(tilt) m', and the tilt axis is Rz(-pan) A x.
// Each Gauss-Newton step then costs one sin/cos pair per joint instead of rebuilding the four
// rotation matrices of pan_axis_from_head().
struct InverseModel {
  GimbalOffsetsT<double> o;
  Eigen::Matrix3d pan_axis_from_world;
  Eigen::Vector3d m;          // boresight in the head frame
  Eigen::Vector3d m_skewed;   // Ry(-s) m
  Eigen::Matrix3d skew;       // Ry(s)
  Eigen::Vector3d tilt_axis;  // Ry(s) x: the tilt axis at pan = 0
  Eigen::Vector3d offset_skewed;  // Ry(-s) camera_offset_m
  Eigen::Matrix3d world_from_pan_axis;
  Eigen::Vector3d base_in_world;

  InverseModel(const Eigen::Isometry3d& world_from_base, const GimbalOffsets& offsets)
      : o(GimbalOffsetsT<double>::from(offsets)) {
    pan_axis_from_world = base_from_pan_axis(o).transpose() * world_from_base.linear().transpose();
    world_from_pan_axis = pan_axis_from_world.transpose();
    base_in_world = world_from_base.translation();
    m = head_from_camera(o).col(2);
    skew = gimbal_detail::rot_y(o.tilt_axis_skew_rad);
    m_skewed = skew.transpose() * m;
    tilt_axis = skew.col(0);
    offset_skewed = skew.transpose() * o.camera_offset_m;
  }
};

// Rz(-pan) Ry(s) Rx(tilt) v for v = Ry(-s) x: pan_axis_from_head(pan, tilt) x.
Eigen::Vector3d pan_axis_from_head_times(const InverseModel& im, const Eigen::Vector3d& v,
                                         double cp, double sp, double ct, double st) {
  const Eigen::Vector3d g(v.x(), ct * v.y() - st * v.z(), st * v.y() + ct * v.z());
  const Eigen::Vector3d h = im.skew * g;
  // Rz(-pan) = [[cp, sp, 0], [-sp, cp, 0], [0, 0, 1]].
  return Eigen::Vector3d(cp * h.x() + sp * h.y(), -sp * h.x() + cp * h.y(), h.z());
}

// Camera centre in the world for encoder joint angles (world_from_camera(...).translation()).
Eigen::Vector3d camera_centre(const InverseModel& im, const JointAngles& j) {
  const double pan = j.pan_rad - im.o.pan_zero_rad, tilt = j.tilt_rad - im.o.tilt_zero_rad;
  return im.base_in_world +
         im.world_from_pan_axis * pan_axis_from_head_times(im, im.offset_skewed, std::cos(pan),
                                                           std::sin(pan), std::cos(tilt),
                                                           std::sin(tilt));
}

// Boresight in the pan-axis frame for true joint angles, with d/dpan and d/dtilt.
struct Boresight {
  Eigen::Vector3d f, df_dpan, df_dtilt;
};

Boresight boresight_from_trig(const InverseModel& im, double cp, double sp, double ct, double st) {
  Boresight b;
  b.f = pan_axis_from_head_times(im, im.m_skewed, cp, sp, ct, st);
  // Rz(-pan) is a rotation by pan about -z: d f / d pan = -z x f.
  b.df_dpan = Eigen::Vector3d(b.f.y(), -b.f.x(), 0.0);
  const Eigen::Vector3d& a = im.tilt_axis;
  const Eigen::Vector3d tilt_axis(cp * a.x() + sp * a.y(), -sp * a.x() + cp * a.y(), a.z());
  b.df_dtilt = tilt_axis.cross(b.f);
  return b;
}

Boresight boresight_in_pan_axis(const InverseModel& im, double pan, double tilt) {
  return boresight_from_trig(im, std::cos(pan), std::sin(pan), std::cos(tilt), std::sin(tilt));
}

// Below this step the cosine and sine of the updated angle come from the angle-addition formulas
// with the step's Taylor series (truncation < |step|^7 / 5040 < 1e-24: exact in double) instead
// of a libm call; larger steps call cos/sin of the new angle.
constexpr double kSmallStepRad = 1e-3;
void advance_trig(double step, double angle, double* c, double* s) {
  if (!(std::abs(step) < kSmallStepRad)) {
    *c = std::cos(angle);
    *s = std::sin(angle);
    return;
  }
  const double q = step * step;
  const double cd = 1.0 - 0.5 * q * (1.0 - q / 12.0 * (1.0 - q / 30.0));
  const double sd = step * (1.0 - q / 6.0 * (1.0 - q / 20.0 * (1.0 - q / 42.0)));
  const double c0 = *c, s0 = *s;
  *c = c0 * cd - s0 * sd;
  *s = s0 * cd + c0 * sd;
}

// Gauss-Newton on (pan, tilt) (or tilt alone when `hold_pan`) so that the boresight f equals the
// unit direction d (both in the pan-axis frame). Returns the final pointing error.
// `trig` (cos pan, sin pan, cos tilt, sin tilt): in, when `trig_valid`, the values at the start
// angles; out, the values at the result.
double refine(const InverseModel& im, const Eigen::Vector3d& d, bool hold_pan, double* pan,
              double* tilt, double* trig, bool trig_valid) {
  double cp, sp, ct, st;
  if (trig_valid) {
    cp = trig[0], sp = trig[1], ct = trig[2], st = trig[3];
  } else {
    cp = std::cos(*pan), sp = std::sin(*pan), ct = std::cos(*tilt), st = std::sin(*tilt);
  }
  Boresight b = boresight_from_trig(im, cp, sp, ct, st);
  for (int step = 0; step < kMaxNewtonSteps; ++step) {
    const Eigen::Vector3d r = b.f - d;
    double dp = 0.0, dt = 0.0;
    if (hold_pan) {
      const double jj = b.df_dtilt.squaredNorm();
      if (jj <= 0.0) break;
      dt = -b.df_dtilt.dot(r) / jj;
    } else {
      // 2x2 normal equations J^T J delta = -J^T r, J = [df/dpan, df/dtilt], by Cramer's rule.
      const double a00 = b.df_dpan.squaredNorm(), a01 = b.df_dpan.dot(b.df_dtilt);
      const double a11 = b.df_dtilt.squaredNorm();
      const double det = a00 * a11 - a01 * a01;
      if (std::abs(det) <= std::numeric_limits<double>::min()) break;
      const double g0 = -b.df_dpan.dot(r), g1 = -b.df_dtilt.dot(r);
      dp = (a11 * g0 - a01 * g1) / det;
      dt = (a00 * g1 - a01 * g0) / det;
    }
    *pan += dp;
    *tilt += dt;
    advance_trig(dp, *pan, &cp, &sp);
    advance_trig(dt, *tilt, &ct, &st);
    b = boresight_from_trig(im, cp, sp, ct, st);
    if (std::abs(dp) + std::abs(dt) < kJointStepToleranceRad) break;
  }
  trig[0] = cp, trig[1] = sp, trig[2] = ct, trig[3] = st;
  return angle_between(b.f, d);
}

// Distance in joint space used to choose between candidate solutions.
double joint_distance(const JointAngles& a, const JointAngles& b) {
  return std::abs(a.pan_rad - b.pan_rad) + std::abs(a.tilt_rad - b.tilt_rad);
}

// Puts an encoder pan on the branch nearest `current` honouring the limits. False if no
// 2*pi-equivalent fits inside the limits (then *pan is clamped to the nearer limit).
bool choose_pan_branch(const JointLimits& limits, double current, double* pan) {
  const double nearest = current + angle_diff(*pan, current);
  if (limits.pan_continuous) {
    *pan = nearest;
    return true;
  }
  // Candidates nearest-first: nearest, nearest +- 2 pi, ...; the pan range is at most a few turns.
  const double turns = std::ceil((limits.pan_max_rad - limits.pan_min_rad) / (2.0 * kPi)) + 1.0;
  double best = std::numeric_limits<double>::quiet_NaN();
  for (double k = -turns; k <= turns; k += 1.0) {
    const double c = nearest + 2.0 * kPi * k;
    if (c < limits.pan_min_rad || c > limits.pan_max_rad) continue;
    if (std::isnan(best) || std::abs(c - current) < std::abs(best - current)) best = c;
  }
  if (!std::isnan(best)) {
    *pan = best;
    return true;
  }
  *pan = std::abs(nearest - limits.pan_min_rad) < std::abs(nearest - limits.pan_max_rad)
             ? limits.pan_min_rad
             : limits.pan_max_rad;
  return false;
}

}  // namespace

const char* to_string(InverseStatus status) {
  switch (status) {
    case InverseStatus::kOk:
      return "ok";
    case InverseStatus::kPanUndefined:
      return "pan undefined (direction along the pan axis): current pan kept";
    case InverseStatus::kOutsideLimits:
      return "outside joint limits: nearest limited solution returned";
    case InverseStatus::kNoConvergence:
      return "no convergence (direction not reachable by this gimbal)";
    case InverseStatus::kInvalidInput:
      return "invalid input (NaN, Inf or zero direction)";
  }
  return "unknown";
}

GimbalKinematics::GimbalKinematics(const Eigen::Isometry3d& world_from_base,
                                   const GimbalOffsets& offsets, const JointLimits& limits)
    : world_from_base_(world_from_base), offsets_(offsets), limits_(limits) {
  if (!world_from_base.matrix().allFinite() || !offsets.camera_offset_m.allFinite()) {
    throw std::invalid_argument("GimbalKinematics: world_from_base / camera_offset_m not finite");
  }
  if (!(limits.tilt_min_rad <= limits.tilt_max_rad) ||
      (!limits.pan_continuous && !(limits.pan_min_rad <= limits.pan_max_rad))) {
    throw std::invalid_argument("GimbalKinematics: joint limits min > max (or NaN)");
  }
}

Eigen::Isometry3d GimbalKinematics::world_from_camera(const JointAngles& joints) const {
  Matrix3T<double> r;
  Vector3T<double> t;
  ptz::core::world_from_camera<double>(world_from_base_.linear(), world_from_base_.translation(),
                                       GimbalOffsetsT<double>::from(offsets_), joints.pan_rad,
                                       joints.tilt_rad, &r, &t);
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.linear() = r;
  pose.translation() = t;
  return pose;
}

Eigen::Vector3d GimbalKinematics::boresight_in_world(const JointAngles& joints) const {
  return world_from_camera(joints).linear().col(2);
}

namespace {

// Per-branch solutions (true joint angles before branch choice and zero offsets) of the last
// point_along_impl() call: point_at() starts the next iteration's Newton steps there.
struct WarmStart {
  bool valid = false;
  double pan[2] = {0.0, 0.0}, tilt[2] = {0.0, 0.0};
  double trig[2][4] = {};  // cos/sin of pan[b], tilt[b]
  int best = 0;            // branch of the returned joints
};

InverseResult point_along_impl(const GimbalKinematics& g, const InverseModel& im,
                               const Eigen::Vector3d& dir_in_world, const JointAngles& current,
                               WarmStart* warm) {
  const GimbalOffsets& offsets = g.offsets();
  const JointLimits& limits = g.limits();
  InverseResult result;
  result.joints = current;
  result.pointing_error_rad = std::numeric_limits<double>::quiet_NaN();
  const double norm = dir_in_world.norm();
  if (!finite(dir_in_world) || !(norm > 0.0) || !std::isfinite(current.pan_rad) ||
      !std::isfinite(current.tilt_rad)) {
    result.status = InverseStatus::kInvalidInput;
    return result;
  }
  // Requested direction in the pan-axis frame, and the boresight in the head frame.
  const Eigen::Vector3d d = (im.pan_axis_from_world * dir_in_world) / norm;
  const Eigen::Vector3d& m = im.m;

  const double off_axis = std::atan2(std::hypot(d.x(), d.y()), d.z());  // angle from pan axis +z
  const bool pan_undefined = off_axis < kPanSingularityRad || kPi - off_axis < kPanSingularityRad;

  // Closed form for the ideal gimbal, corrected for the mount's yaw and pitch, then Newton
  // (or, inside point_at, Newton from the previous iteration's solution of the same branch).
  const bool warm_ok = warm != nullptr && warm->valid;
  double az = 0.0, el = 0.0, m_az = 0.0, m_el = 0.0;
  if (!warm_ok || pan_undefined) {
    az = std::atan2(d.x(), d.y());
    el = std::atan2(d.z(), std::hypot(d.x(), d.y()));
    m_az = std::atan2(m.x(), m.y());
    m_el = std::atan2(m.z(), std::hypot(m.x(), m.y()));
  }
  const double current_pan_true = current.pan_rad - offsets.pan_zero_rad;

  struct Candidate {
    JointAngles joints;
    double error;
    bool in_limits;
  };
  std::array<Candidate, 2> candidates;
  for (int branch = 0; branch < 2; ++branch) {
    double pan = 0.0, tilt = 0.0;
    if (warm_ok && !pan_undefined) {
      pan = warm->pan[branch];
      tilt = warm->tilt[branch];
    } else {
      pan = pan_undefined ? current_pan_true : az - m_az;
      tilt = el - m_el;
      if (branch == 1) {
        // The flipped solution: pan + pi, tilt mirrored about the zenith/nadir.
        if (!pan_undefined) pan += kPi;
        tilt = (el >= 0 ? kPi : -kPi) - el - m_el;
      }
    }
    double trig[4];
    const bool trig_in = warm_ok && !pan_undefined;
    if (trig_in) std::copy(warm->trig[branch], warm->trig[branch] + 4, trig);
    const double error = refine(im, d, pan_undefined, &pan, &tilt, trig, trig_in);
    if (warm != nullptr) {
      warm->pan[branch] = pan;
      warm->tilt[branch] = tilt;
      std::copy(trig, trig + 4, warm->trig[branch]);
    }
    JointAngles j{pan + offsets.pan_zero_rad, wrap_pi(tilt) + offsets.tilt_zero_rad};
    bool in_limits = true;
    if (pan_undefined) {
      j.pan_rad = current.pan_rad;
    } else {
      in_limits = choose_pan_branch(limits, current.pan_rad, &j.pan_rad);
    }
    if (j.tilt_rad < limits.tilt_min_rad || j.tilt_rad > limits.tilt_max_rad) {
      in_limits = false;
      j.tilt_rad = std::clamp(j.tilt_rad, limits.tilt_min_rad, limits.tilt_max_rad);
    }
    candidates[branch] = {j, error, in_limits};
  }
  if (warm != nullptr) warm->valid = !pan_undefined;
  auto better = [&](const Candidate& a, const Candidate& b) {
    const bool a_good = a.error <= kConvergedPointingRad, b_good = b.error <= kConvergedPointingRad;
    if (a_good != b_good) return a_good;
    if (a.in_limits != b.in_limits) return a.in_limits;
    return joint_distance(a.joints, current) < joint_distance(b.joints, current);
  };
  const int best_branch = better(candidates[0], candidates[1]) ? 0 : 1;
  const Candidate& best = candidates[best_branch];
  if (warm != nullptr) warm->best = best.in_limits ? best_branch : -1;
  result.joints = best.joints;
  // Inside the limits the returned joints are the refined ones (up to 2 pi and the zero offsets),
  // so their error is the refinement's (an angle, the same in every frame); a clamped joint
  // moves the boresight: measure it.
  result.pointing_error_rad =
      best.in_limits ? best.error
                     : angle_between(g.boresight_in_world(best.joints), dir_in_world);
  if (best.error > kConvergedPointingRad && !pan_undefined) {
    result.status = InverseStatus::kNoConvergence;
  } else if (!best.in_limits) {
    result.status = InverseStatus::kOutsideLimits;
  } else if (pan_undefined) {
    result.status = InverseStatus::kPanUndefined;
  } else {
    result.status = InverseStatus::kOk;
  }
  return result;
}

}  // namespace

InverseResult GimbalKinematics::point_along(const Eigen::Vector3d& dir_in_world,
                                            const JointAngles& current) const {
  return point_along_impl(*this, InverseModel(world_from_base_, offsets_), dir_in_world, current,
                          nullptr);
}

InverseResult GimbalKinematics::point_at(const Eigen::Vector3d& point_in_world,
                                         const JointAngles& current) const {
  if (!finite(point_in_world)) {
    InverseResult bad;
    bad.joints = current;
    bad.pointing_error_rad = std::numeric_limits<double>::quiet_NaN();
    return bad;
  }
  // Fixed point over the camera centre: aim from where the camera centre will be. Converges
  // geometrically with ratio ~ |camera offset| / range.
  Eigen::Vector3d centre = world_from_base_.translation();
  const InverseModel im(world_from_base_, offsets_);
  WarmStart warm;
  InverseResult result;
  for (int it = 0; it < kMaxPointAtIterations; ++it) {
    result = point_along_impl(*this, im, point_in_world - centre, current, &warm);
    if (result.status == InverseStatus::kInvalidInput ||
        result.status == InverseStatus::kNoConvergence) {
      return result;
    }
    // The returned joints' cos/sin are the refinement's (2 pi and the zero offsets apart) unless
    // a limit clamped them.
    const double* tr = warm.best >= 0 ? warm.trig[warm.best] : nullptr;
    const Eigen::Vector3d next =
        tr ? (im.base_in_world + im.world_from_pan_axis * pan_axis_from_head_times(
                                                             im, im.offset_skewed, tr[0], tr[1],
                                                             tr[2], tr[3]))
           : camera_centre(im, result.joints);
    const double moved = (next - centre).norm();
    centre = next;
    if (moved <= kPointAtToleranceM) {
      // Angle between the boresight and the ray to the point, both in the pan-axis frame.
      const Boresight b = boresight_in_pan_axis(im, result.joints.pan_rad - im.o.pan_zero_rad,
                                                result.joints.tilt_rad - im.o.tilt_zero_rad);
      result.pointing_error_rad =
          angle_between(b.f, im.pan_axis_from_world * (point_in_world - centre));
      return result;
    }
  }
  result.status = InverseStatus::kNoConvergence;
  return result;
}

}  // namespace ptz::core
