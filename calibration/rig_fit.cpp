// RigModel fit: bundle adjustment of the master camera, both gimbals' kinematics and the points on
// the calibration plane (Ceres, autodiff, Huber loss, quaternion manifold for the slave base).
//
// Gauge: the world frame is the master's base frame, so the master's pan zero and pan-axis tilt
// are fixed at 0 (they are a rotation of that frame); the slave's pan zero and pan-axis tilt are
// fixed at 0 too (the slave base rotation absorbs them). Camera pitch equals tilt zero for both
// gimbals (same rotation axis) and is fixed; the slave camera's roll does not move the boresight
// and is fixed. Scale comes from the baseline prior.
#include <ceres/ceres.h>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <sstream>
#include <stdexcept>
#include <tuple>

#include "calibration/pointing_fit.hpp"
#include "core/angles.hpp"
#include "core/gimbal_impl.hpp"

namespace ptz::calibration {
namespace {

using core::GimbalOffsetsT;
using core::Matrix3T;
using core::Vector3T;

constexpr int kIntrinsics = 8;  // fx, fy, cx, cy, k1, k2, p1, p2
enum IntrinsicIndex { kFx = 0, kFy, kCx, kCy, kK1, kK2, kP1, kP2 };
constexpr int kOffsets = core::kGimbalOffsetParams;
// Loose prior on the principal point when no chessboard prior is given (px).
constexpr double kPrincipalPointLooseSigmaPx = 50.0;

// Brown-Conrady (k3 = 0) with coefficients as parameters (core's version takes fixed doubles).
template <typename T>
void distort(const T* in, const T& x, const T& y, T* xd, T* yd) {
  const T r2 = x * x + y * y;
  const T radial = T(1.0) + r2 * (in[kK1] + r2 * in[kK2]);
  *xd = x * radial + T(2.0) * in[kP1] * x * y + in[kP2] * (r2 + T(2.0) * x * x);
  *yd = y * radial + in[kP1] * (r2 + T(2.0) * y * y) + T(2.0) * in[kP2] * x * y;
}

struct MasterPixelCost {
  core::JointAngles joints;
  Eigen::Vector2d pixel;
  double inv_sigma;
  template <typename T>
  bool operator()(const T* intr, const T* off, const T* point, T* res) const {
    const auto o = GimbalOffsetsT<T>::from_array(off);
    Matrix3T<T> r;
    Vector3T<T> t;
    core::base_from_camera(o, T(joints.pan_rad), T(joints.tilt_rad), &r, &t);
    const Vector3T<T> p(point[0], point[1], point[2]);
    const Vector3T<T> pc = r.transpose() * (p - t);
    if (!(pc.z() > T(0.0))) return false;
    T xd, yd;
    distort(intr, T(pc.x() / pc.z()), T(pc.y() / pc.z()), &xd, &yd);
    res[0] = (intr[kFx] * xd + intr[kCx] - T(pixel.x())) * T(inv_sigma);
    res[1] = (intr[kFy] * yd + intr[kCy] - T(pixel.y())) * T(inv_sigma);
    return true;
  }
};

struct SlaveCost {
  core::JointAngles joints;
  Eigen::Vector2d offset_normalised;  // measured target offset / focal length (0 if ignored)
  double inv_sigma;
  template <typename T>
  bool operator()(const T* q, const T* tb, const T* off, const T* point, T* res) const {
    const Eigen::Map<const Eigen::Quaternion<T>> world_from_base(q);
    const auto o = GimbalOffsetsT<T>::from_array(off);
    Matrix3T<T> r;
    Vector3T<T> t;
    core::world_from_camera<T>(world_from_base.toRotationMatrix(), Vector3T<T>(tb[0], tb[1], tb[2]),
                               o, T(joints.pan_rad), T(joints.tilt_rad), &r, &t);
    const Vector3T<T> p(point[0], point[1], point[2]);
    const Vector3T<T> pc = r.transpose() * (p - t);
    if (!(pc.z() > T(0.0))) return false;
    res[0] = (pc.x() / pc.z() - T(offset_normalised.x())) * T(inv_sigma);
    res[1] = (pc.y() / pc.z() - T(offset_normalised.y())) * T(inv_sigma);
    return true;
  }
};

// Point on the plane w . x = 1 (w = normal / distance): signed distance / sigma.
struct PlaneCost {
  double inv_sigma;
  template <typename T>
  bool operator()(const T* w, const T* point, T* res) const {
    using std::sqrt;
    const T norm = sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
    res[0] = ((w[0] * point[0] + w[1] * point[1] + w[2] * point[2]) - T(1.0)) / norm * T(inv_sigma);
    return true;
  }
};

// Measured distance of the plane w . x = 1 from the origin (1 / |w|).
struct PlaneDistancePrior {
  double distance, inv_sigma;
  template <typename T>
  bool operator()(const T* w, T* res) const {
    using std::sqrt;
    res[0] = (T(1.0) / sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]) - T(distance)) * T(inv_sigma);
    return true;
  }
};

// Known orientation of the plane w . x = 1 (PlaneOrientationPrior), in radians / sigma:
// perpendicular: the normal's component along `axis` (sine of the plane's angle to the axis);
// parallel: the normal's components across `axis` (rank 2: the third is ~0 near the solution).
struct PlaneOrientationCost {
  Eigen::Vector3d axis;  // unit
  bool perpendicular;
  double inv_sigma;
  template <typename T>
  bool operator()(const T* w, T* res) const {
    const Vector3T<T> n = Vector3T<T>(w[0], w[1], w[2]).normalized();
    if (perpendicular) {
      res[0] = n.dot(axis.cast<T>()) * T(inv_sigma);
      res[1] = res[2] = T(0.0);
    } else {
      Vector3T<T> c = n.cross(axis.cast<T>());
      for (int i = 0; i < 3; ++i) res[i] = c[i] * T(inv_sigma);
    }
    return true;
  }
};

// A surveyed point: the fitted point rotated into ENU against the survey (m / sigma).
struct SurveyTieCost {
  Eigen::Vector3d enu;
  double inv_sigma;
  template <typename T>
  bool operator()(const T* q, const T* point, T* res) const {
    const Eigen::Map<const Eigen::Quaternion<T>> world_from_fit(q);
    const Vector3T<T> p = world_from_fit * Vector3T<T>(point[0], point[1], point[2]);
    for (int i = 0; i < 3; ++i) res[i] = (p[i] - T(enu[i])) * T(inv_sigma);
    return true;
  }
};

// Prior on the free gimbal offsets.
struct OffsetPrior {
  double mean[kOffsets];
  double inv_sigma[kOffsets];
  template <typename T>
  bool operator()(const T* off, T* res) const {
    for (int i = 0; i < kOffsets; ++i) res[i] = (off[i] - T(mean[i])) * T(inv_sigma[i]);
    return true;
  }
};

struct IntrinsicsPriorCost {
  double mean[kIntrinsics];
  double inv_sigma[kIntrinsics];
  template <typename T>
  bool operator()(const T* intr, T* res) const {
    for (int i = 0; i < kIntrinsics; ++i) res[i] = (intr[i] - T(mean[i])) * T(inv_sigma[i]);
    return true;
  }
};

struct BaselinePrior {
  Eigen::Vector3d guess;
  double baseline, inv_sigma_length, inv_sigma_position;
  template <typename T>
  bool operator()(const T* tb, T* res) const {
    using std::sqrt;
    res[0] =
        (sqrt(tb[0] * tb[0] + tb[1] * tb[1] + tb[2] * tb[2]) - T(baseline)) * T(inv_sigma_length);
    for (int i = 0; i < 3; ++i) res[1 + i] = (tb[i] - T(guess[i])) * T(inv_sigma_position);
    return true;
  }
};

std::string check_data(std::span<const Correspondence> data, const RigFitOptions& o) {
  if (static_cast<int>(data.size()) < o.min_points) {
    return "rig model needs at least " + std::to_string(o.min_points) + " correspondences, got " +
           std::to_string(data.size());
  }
  double pmin = 1e9, pmax = -1e9, tmin = 1e9, tmax = -1e9;
  for (size_t k = 0; k < data.size(); ++k) {
    const auto& c = data[k];
    if (!std::isfinite(c.master.pan_rad) || !std::isfinite(c.master.tilt_rad) ||
        !c.master_pixel.allFinite() || !std::isfinite(c.slave.pan_rad) ||
        !std::isfinite(c.slave.tilt_rad) || !c.slave_offset_px.allFinite()) {
      return "correspondence " + std::to_string(k) + " is not finite";
    }
    const double p = core::angle_diff(c.master.pan_rad, data[0].master.pan_rad);
    pmin = std::min(pmin, p);
    pmax = std::max(pmax, p);
    tmin = std::min(tmin, c.master.tilt_rad);
    tmax = std::max(tmax, c.master.tilt_rad);
  }
  auto deg = [](double r) { return std::to_string(core::rad_to_deg(r)); };
  if (tmax - tmin < o.min_master_tilt_span_rad) {
    return "data from pure pan only: master tilt spans " + deg(tmax - tmin) + " deg < " +
           deg(o.min_master_tilt_span_rad) + " deg; tilt-axis offsets are unobservable";
  }
  if (pmax - pmin < o.min_master_pan_span_rad) {
    return "data from pure tilt only: master pan spans " + deg(pmax - pmin) + " deg < " +
           deg(o.min_master_pan_span_rad) + " deg; pan-axis offsets are unobservable";
  }
  // Duplicates: identical master joints and pixel.
  std::vector<int> order(data.size());
  for (size_t k = 0; k < order.size(); ++k) order[k] = static_cast<int>(k);
  auto key = [&](int k) {
    const auto& c = data[static_cast<size_t>(k)];
    return std::make_tuple(c.master.pan_rad, c.master.tilt_rad, c.master_pixel.x(),
                           c.master_pixel.y());
  };
  std::sort(order.begin(), order.end(), [&](int a, int b) { return key(a) < key(b); });
  for (size_t k = 1; k < order.size(); ++k) {
    if (key(order[k]) == key(order[k - 1])) {
      return "correspondences " + std::to_string(std::min(order[k], order[k - 1])) + " and " +
             std::to_string(std::max(order[k], order[k - 1])) +
             " are duplicates (same master joints and pixel)";
    }
  }
  return {};
}

// Midpoint of the closest approach of two rays; false if (nearly) parallel or behind.
bool midpoint(const Eigen::Vector3d& o1, const Eigen::Vector3d& d1, const Eigen::Vector3d& o2,
              const Eigen::Vector3d& d2, Eigen::Vector3d* x) {
  const Eigen::Vector3d w = o1 - o2;
  const double b = d1.dot(d2), d = d1.dot(w), e = d2.dot(w);
  const double denom = 1.0 - b * b;
  constexpr double kMinDenom = 1e-10;
  if (denom < kMinDenom) return false;
  const double s = (b * e - d) / denom, t = (e - b * d) / denom;
  if (s <= 0.0 || t <= 0.0) return false;
  *x = 0.5 * (o1 + s * d1 + o2 + t * d2);
  return true;
}

// Everything the solver moves; one copy per start.
struct FitState {
  double intr[kIntrinsics] = {};
  double master_off[kOffsets] = {};
  double slave_off[kOffsets] = {};
  double slave_q[4] = {0, 0, 0, 1};  // Eigen order x, y, z, w
  double slave_t[3] = {};
  double plane_w[3] = {};
  double world_q[4] = {0, 0, 0, 1};  // ENU from the fit's frame (surveyed points only)
  std::vector<Eigen::Vector3d> points;
  ceres::Solver::Summary summary;
};

// Parameters held at their current values in a solve, beyond the gauge's.
struct HeldFixed {
  std::vector<int> intrinsics, master, slave;
};
// The staged start's first solve: distortion, camera centre offsets, camera yaw and tilt-axis skew
// of both gimbals held; focal lengths, principal point, tilt zeros, slave base and points free.
const HeldFixed kStagedFixed{{kK1, kK2, kP1, kP2},
                             {core::kCameraOffsetX, core::kCameraOffsetY, core::kCameraOffsetZ,
                              core::kCameraYaw, core::kTiltAxisSkew, core::kCameraRoll},
                             {core::kCameraOffsetX, core::kCameraOffsetY, core::kCameraOffsetZ,
                              core::kCameraYaw, core::kTiltAxisSkew}};

// Shared points: every correspondence uses the point of the first one with its point_id.
std::vector<size_t> shared_point_blocks(std::span<const Correspondence> data) {
  std::vector<size_t> block_of(data.size());
  std::map<int, size_t> first;
  for (size_t k = 0; k < data.size(); ++k) {
    block_of[k] = k;
    if (data[k].point_id < 0) continue;
    const auto [it, inserted] = first.emplace(data[k].point_id, k);
    if (!inserted) block_of[k] = it->second;
  }
  return block_of;
}

Eigen::Vector2d slave_offset_normalised(const Correspondence& c, const RigFitOptions& o,
                                        double fpx) {
  return o.offset_use == OffsetUse::kFold && fpx > 0 ? Eigen::Vector2d(c.slave_offset_px / fpx)
                                                     : Eigen::Vector2d::Zero();
}

// The data and the guess every start shares. The priors are centred on the guess, so each start
// solves the same problem and their final costs compare.
struct FitProblem {
  std::span<const Correspondence> data;  // the correspondences, then the surveyed sightings
  const RigFitOptions& o;
  std::vector<size_t> block_of;
  double fpx;
  const FitState& guess;
  size_t first_surveyed;  // data[first_surveyed + i] is o.surveyed_points[i]'s sighting
  // Correspondences whose point starts behind a camera (a wrong triangulation) would stop Ceres at
  // its first evaluation: left out, with their whole shared-point group.
  std::vector<char> usable = usable_blocks();

  std::vector<char> usable_blocks() const {
    std::vector<char> u(data.size(), 1);
    for (size_t k = 0; k < data.size(); ++k) {
      double r[2];
      const size_t b = block_of[k];
      const Eigen::Vector3d& x = guess.points[b];
      const MasterPixelCost mc{data[k].master, data[k].master_pixel, 1.0};
      const SlaveCost sc{data[k].slave, slave_offset_normalised(data[k], o, fpx), 1.0};
      if (!x.allFinite() || !mc(guess.intr, guess.master_off, x.data(), r) ||
          !sc(guess.slave_q, guess.slave_t, guess.slave_off, x.data(), r)) {
        u[b] = 0;
      }
    }
    return u;
  }
};

// The whole problem on *s's parameter blocks, with `held` parameters fixed.
void build_problem(const FitProblem& fp, const HeldFixed& held, FitState* s,
                   ceres::Problem& problem) {
  const RigFitOptions& o = fp.o;
  const std::vector<size_t>& block_of = fp.block_of;
  ceres::LossFunction* loss = new ceres::HuberLoss(o.huber_sigmas);  // owned by the problem
  for (size_t k = 0; k < fp.data.size(); ++k) {
    const auto& c = fp.data[k];
    if (!fp.usable[block_of[k]]) continue;
    const double w = std::sqrt(std::clamp(c.quality, 1e-3, 1.0));
    problem.AddResidualBlock(
        new ceres::AutoDiffCostFunction<MasterPixelCost, 2, kIntrinsics, kOffsets, 3>(
            new MasterPixelCost{c.master, c.master_pixel, w / o.master_pixel_sigma_px}),
        loss, s->intr, s->master_off, s->points[block_of[k]].data());
    if (block_of[k] != k) continue;  // the slave measurement and plane tie are counted once
    problem.AddResidualBlock(
        new ceres::AutoDiffCostFunction<SlaveCost, 2, 4, 3, kOffsets, 3>(new SlaveCost{
            c.slave, slave_offset_normalised(c, o, fp.fpx), w / o.slave_angle_sigma_rad}),
        loss, s->slave_q, s->slave_t, s->slave_off, s->points[k].data());
    if (o.plane_residuals) {
      problem.AddResidualBlock(
          new ceres::AutoDiffCostFunction<PlaneCost, 1, 3, 3>(new PlaneCost{1.0 / o.plane_sigma_m}),
          nullptr, s->plane_w, s->points[k].data());
    }
  }
  problem.SetManifold(s->slave_q, new ceres::EigenQuaternionManifold);
  for (size_t i = 0; i < o.surveyed_points.size(); ++i) {
    const size_t k = fp.first_surveyed + i;
    if (!fp.usable[block_of[k]]) continue;
    problem.AddResidualBlock(
        new ceres::AutoDiffCostFunction<SurveyTieCost, 3, 4, 3>(
            new SurveyTieCost{o.surveyed_points[i].enu_m, 1.0 / o.survey_sigma_m}),
        nullptr, s->world_q, s->points[k].data());
  }
  if (!o.surveyed_points.empty())
    problem.SetManifold(s->world_q, new ceres::EigenQuaternionManifold);
  if (o.plane_distance_prior_m && o.plane_residuals) {
    problem.AddResidualBlock(
        new ceres::AutoDiffCostFunction<PlaneDistancePrior, 1, 3>(
            new PlaneDistancePrior{*o.plane_distance_prior_m, 1.0 / o.plane_distance_sigma_m}),
        nullptr, s->plane_w);
  }
  if (o.plane_orientation_prior && o.plane_residuals) {
    const PlaneOrientationPrior& p = *o.plane_orientation_prior;
    problem.AddResidualBlock(
        new ceres::AutoDiffCostFunction<PlaneOrientationCost, 3, 3>(new PlaneOrientationCost{
            p.axis.normalized(), p.relation == PlaneOrientationPrior::Relation::kPerpendicular,
            1.0 / p.sigma_rad}),
        nullptr, s->plane_w);
  }

  // Offsets: which are free (see the gauge note at the top), with priors centred on the guess.
  auto offset_prior = [&](double* block, const double* mean, std::vector<int> fixed,
                          const std::vector<int>& also_held) {
    OffsetPrior* prior = new OffsetPrior;
    std::copy(mean, mean + kOffsets, prior->mean);
    for (int i = 0; i < kOffsets; ++i) {
      const bool position =
          i == core::kCameraOffsetX || i == core::kCameraOffsetY || i == core::kCameraOffsetZ;
      prior->inv_sigma[i] = 1.0 / (position                ? o.offset_position_sigma_m
                                   : i == core::kCameraYaw ? o.camera_yaw_sigma_rad
                                                           : o.offset_angle_sigma_rad);
    }
    for (int i : fixed) prior->inv_sigma[i] = 0.0;
    problem.AddResidualBlock(
        new ceres::AutoDiffCostFunction<OffsetPrior, kOffsets, kOffsets>(prior), nullptr, block);
    for (int i : also_held) {
      if (std::find(fixed.begin(), fixed.end(), i) == fixed.end()) fixed.push_back(i);
    }
    problem.SetManifold(block, new ceres::SubsetManifold(kOffsets, fixed));
  };
  offset_prior(s->master_off, fp.guess.master_off,
               {core::kPanZero, core::kPanAxisTiltX, core::kPanAxisTiltY, core::kCameraPitch},
               held.master);
  offset_prior(s->slave_off, fp.guess.slave_off,
               {core::kPanZero, core::kPanAxisTiltX, core::kPanAxisTiltY, core::kCameraPitch,
                core::kCameraRoll},
               held.slave);

  // Intrinsics: chessboard prior if given, else a loose principal-point prior only.
  {
    IntrinsicsPriorCost* prior = new IntrinsicsPriorCost;
    std::copy(fp.guess.intr, fp.guess.intr + kIntrinsics, prior->mean);
    std::fill(prior->inv_sigma, prior->inv_sigma + kIntrinsics, 0.0);
    if (o.intrinsics_prior) {
      const auto& p = *o.intrinsics_prior;
      prior->inv_sigma[kFx] = prior->inv_sigma[kFy] = 1.0 / p.focal_sigma_px;
      prior->inv_sigma[kCx] = prior->inv_sigma[kCy] = 1.0 / p.principal_point_sigma_px;
      for (int i : {kK1, kK2, kP1, kP2}) prior->inv_sigma[i] = 1.0 / p.distortion_sigma;
    } else {
      prior->inv_sigma[kCx] = prior->inv_sigma[kCy] = 1.0 / kPrincipalPointLooseSigmaPx;
    }
    problem.AddResidualBlock(
        new ceres::AutoDiffCostFunction<IntrinsicsPriorCost, kIntrinsics, kIntrinsics>(prior),
        nullptr, s->intr);
    std::vector<int> fixed = held.intrinsics;
    if (!o.fit_tangential) {
      for (int i : {kP1, kP2}) {
        if (std::find(fixed.begin(), fixed.end(), i) == fixed.end()) fixed.push_back(i);
      }
    }
    if (!fixed.empty()) problem.SetManifold(s->intr, new ceres::SubsetManifold(kIntrinsics, fixed));
  }
  problem.AddResidualBlock(new ceres::AutoDiffCostFunction<BaselinePrior, 4, 3>(new BaselinePrior{
                               o.slave_base_guess_m, o.baseline_m, 1.0 / o.baseline_sigma_m,
                               1.0 / o.slave_base_sigma_m}),
                           nullptr, s->slave_t);
}

// One Ceres solve of the whole problem from *s, with `held` parameters fixed; *s is updated.
void solve(const FitProblem& fp, const HeldFixed& held, FitState* s) {
  ceres::Problem problem;
  build_problem(fp, held, s, problem);
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_SCHUR;
  so.max_num_iterations = fp.o.max_iterations;
  so.num_threads = 1;
  so.function_tolerance = 1e-12;
  so.gradient_tolerance = 1e-14;
  so.parameter_tolerance = 1e-12;
  so.logging_type = ceres::SILENT;
  ceres::Solve(so, &problem, &s->summary);
}

// Names of a block's ambient coordinates, for the rank-deficiency message.
std::vector<std::string> coordinate_names(const std::string& block, int size) {
  static const char* const kIntrinsicNames[kIntrinsics] = {"fx", "fy", "cx", "cy",
                                                           "k1", "k2", "p1", "p2"};
  static const char* const kOffsetNames[kOffsets] = {
      "pan zero",       "tilt zero",       "pan-axis tilt x", "pan-axis tilt y",
      "tilt-axis skew", "camera offset x", "camera offset y", "camera offset z",
      "camera roll",    "camera pitch",    "camera yaw"};
  std::vector<std::string> out;
  for (int i = 0; i < size; ++i) {
    if (block == "master camera")
      out.push_back(block + " " + kIntrinsicNames[i]);
    else if (block == "master" || block == "slave")
      out.push_back(block + " " + kOffsetNames[i]);
    else
      out.push_back(block + " " + "xyzw"[i]);
  }
  return out;
}

// The covariance of the rig parameters at *s: J^T J of the whole problem (Ceres' Jacobian in
// each block's tangent space, the robust loss applied), the points eliminated by their Schur
// complement (every residual touches at most one point), inverted after Jacobi scaling so that
// the rank test does not depend on units; scaled by the a-posteriori variance factor.
RigParameterSigmas parameter_sigmas(const FitProblem& fp, FitState s) {
  RigParameterSigmas out;
  ceres::Problem problem;
  build_problem(fp, {}, &s, problem);
  const bool surveyed = problem.HasParameterBlock(s.world_q);
  struct Block {
    const double* data;
    int ambient;
    std::string name;
    bool rotation;  // a quaternion: its tangent columns are rotations about x, y, z
  };
  std::vector<Block> rig = {{s.intr, kIntrinsics, "master camera", false},
                            {s.master_off, kOffsets, "master", false},
                            {s.slave_off, kOffsets, "slave", false},
                            {s.slave_q, 4, "slave base rotation", true},
                            {s.slave_t, 3, "slave base position", false}};
  if (surveyed) rig.push_back({s.world_q, 4, "ENU rotation", true});
  if (problem.HasParameterBlock(s.plane_w)) {
    rig.push_back({s.plane_w, 3, "calibration plane", false});
  }
  // Columns: the rig blocks (dense), then every point (3 each).
  ceres::Problem::EvaluateOptions eo;
  std::vector<int> offset;  // tangent column of each rig block
  // Reported coordinates from tangent columns: Plus' Jacobian (ambient x tangent); rotations:
  // 2 I, as Ceres' quaternion tangent vector is half the rotation angle (about x, y, z).
  std::vector<Eigen::MatrixXd> lift;
  std::vector<std::string> names;  // per dense column
  int dense = 0;
  for (const Block& b : rig) {
    double* d = const_cast<double*>(b.data);
    eo.parameter_blocks.push_back(d);
    const int t = problem.ParameterBlockTangentSize(d);
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> l(b.ambient, t);
    if (b.rotation) {
      l = 2.0 * Eigen::MatrixXd::Identity(t, t);
    } else if (const ceres::Manifold* m = problem.GetManifold(d)) {
      m->PlusJacobian(d, l.data());
    } else {
      l.setIdentity();
    }
    const std::vector<std::string> coords = coordinate_names(b.name, b.ambient);
    for (int j = 0; j < t; ++j) {
      int row = 0;
      l.col(j).cwiseAbs().maxCoeff(&row);
      names.push_back(b.rotation ? b.name + " " + "xyz"[j] : coords[static_cast<size_t>(row)]);
    }
    offset.push_back(dense);
    lift.emplace_back(l);
    dense += t;
  }
  std::vector<double*> all;
  problem.GetParameterBlocks(&all);
  int points = 0;  // every other block is a point (3 coordinates), in columns after the rig's
  for (double* b : all) {
    if (std::find(eo.parameter_blocks.begin(), eo.parameter_blocks.end(), b) !=
        eo.parameter_blocks.end())
      continue;
    if (problem.ParameterBlockTangentSize(b) != 3) {
      out.error = "an unexpected parameter block of size " +
                  std::to_string(problem.ParameterBlockTangentSize(b));
      return out;
    }
    ++points;
    eo.parameter_blocks.push_back(b);
  }
  double cost = 0.0;
  ceres::CRSMatrix jac;
  if (!problem.Evaluate(eo, &cost, nullptr, nullptr, &jac)) {
    out.error = "the residuals could not be evaluated at the solution";
    return out;
  }
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(dense, dense);
  std::vector<Eigen::MatrixXd> b(static_cast<size_t>(points), Eigen::MatrixXd::Zero(dense, 3));
  std::vector<Eigen::Matrix3d> c(static_cast<size_t>(points), Eigen::Matrix3d::Zero());
  for (int r = 0; r < jac.num_rows; ++r) {
    Eigen::VectorXd row_dense = Eigen::VectorXd::Zero(dense);
    Eigen::Vector3d row_point = Eigen::Vector3d::Zero();
    int point = -1;
    for (int k = jac.rows[r]; k < jac.rows[r + 1]; ++k) {
      const int col = jac.cols[k];
      if (col < dense) {
        row_dense[col] = jac.values[k];
      } else {
        point = (col - dense) / 3;
        row_point[(col - dense) % 3] = jac.values[k];
      }
    }
    a.noalias() += row_dense * row_dense.transpose();
    if (point >= 0) {
      b[static_cast<size_t>(point)].noalias() += row_dense * row_point.transpose();
      c[static_cast<size_t>(point)].noalias() += row_point * row_point.transpose();
    }
  }
  // Schur complement of the points: the rig parameters' information with every point free. A
  // point whose residuals all sit in the robust loss's linear part can lose a direction (Ceres'
  // correction removes each residual's own direction); H >= 0 then makes B null along it too, so
  // the pseudo-inverse of its block is exact.
  for (int p = 0; p < points; ++p) {
    const Eigen::Matrix3d& cp = c[static_cast<size_t>(p)];
    const Eigen::Vector3d scale = cp.diagonal().cwiseMax(1e-300).cwiseSqrt().cwiseInverse();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(scale.asDiagonal() * cp * scale.asDiagonal());
    Eigen::Vector3d inverse = Eigen::Vector3d::Zero();
    for (int i = 0; i < 3; ++i) {
      if (es.eigenvalues()[i] > 1e-12 * es.eigenvalues()[2]) inverse[i] = 1.0 / es.eigenvalues()[i];
    }
    const Eigen::Matrix3d cinv = scale.asDiagonal() * es.eigenvectors() * inverse.asDiagonal() *
                                 es.eigenvectors().transpose() * scale.asDiagonal();
    a.noalias() -= b[static_cast<size_t>(p)] * cinv * b[static_cast<size_t>(p)].transpose();
  }
  const Eigen::VectorXd d = a.diagonal().cwiseMax(0.0).cwiseSqrt();
  for (int i = 0; i < dense; ++i) {
    if (!(d[i] > 0)) {
      out.error = names[static_cast<size_t>(i)] + " is not seen by the data or any prior";
      return out;
    }
  }
  const Eigen::MatrixXd as = d.cwiseInverse().asDiagonal() * a * d.cwiseInverse().asDiagonal();
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(as);
  constexpr double kMinReciprocalCondition = 1e-12;
  if (!(es.eigenvalues()[0] > kMinReciprocalCondition * es.eigenvalues()[dense - 1])) {
    // Name the parameters of the free direction (its largest components).
    const Eigen::VectorXd v = es.eigenvectors().col(0);
    std::vector<int> order(static_cast<size_t>(dense));
    for (int i = 0; i < dense; ++i) order[static_cast<size_t>(i)] = i;
    std::sort(order.begin(), order.end(),
              [&](int x, int y) { return std::abs(v[x]) > std::abs(v[y]); });
    out.error = "the data and priors leave a combination of parameters free:";
    for (size_t i = 0; i < 3 && i < order.size(); ++i) out.error += " " + names[order[i]] + ",";
    out.error.back() = ' ';
    out.error += "(Jacobian rank deficient at the solution)";
    return out;
  }
  const Eigen::MatrixXd tangent_cov = d.cwiseInverse().asDiagonal() * es.eigenvectors() *
                                      es.eigenvalues().cwiseInverse().asDiagonal() *
                                      es.eigenvectors().transpose() * d.cwiseInverse().asDiagonal();

  // Variance factor: the weighted residuals' scatter against the sigmas they were weighted with.
  int free_parameters = 0;
  for (double* blk : all) free_parameters += problem.ParameterBlockTangentSize(blk);
  const int dof = problem.NumResiduals() - free_parameters;
  out.variance_factor = dof > 0 ? 2.0 * cost / dof : 1.0;
  const double scale = std::sqrt(std::max(out.variance_factor, 1.0));

  using Matrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  auto index_of = [&](const double* data) {
    for (size_t i = 0; i < rig.size(); ++i)
      if (rig[i].data == data) return i;
    return rig.size();
  };
  // Covariance of two rig blocks in their reported coordinates (rotations: angles, rad).
  auto block = [&](const double* x, const double* y) {
    const size_t i = index_of(x), j = index_of(y);
    const Eigen::MatrixXd& li = lift[i];
    const Eigen::MatrixXd& lj = lift[j];
    return Matrix(li * tangent_cov.block(offset[i], offset[j], li.cols(), lj.cols()) *
                  lj.transpose() * (scale * scale));
  };
  const Matrix intr = block(s.intr, s.intr);
  const Matrix moff = block(s.master_off, s.master_off);
  const Matrix soff = block(s.slave_off, s.slave_off);
  const Matrix st = block(s.slave_t, s.slave_t);
  const Matrix sq = block(s.slave_q, s.slave_q);
  const Matrix intr_moff = block(s.intr, s.master_off);
  auto sd = [](const Matrix& c, int i) { return std::sqrt(std::max(c(i, i), 0.0)); };
  auto corr = [](double cov, double sa, double sb) {
    return sa > 0 && sb > 0 ? cov / (sa * sb) : 0.0;
  };

  out.master_pinhole = {sd(intr, kFx), sd(intr, kFy), sd(intr, kCx), sd(intr, kCy), 0.0};
  out.master_distortion.k1 = sd(intr, kK1), out.master_distortion.k2 = sd(intr, kK2);
  out.master_distortion.p1 = sd(intr, kP1), out.master_distortion.p2 = sd(intr, kP2);
  auto offsets = [&](const Matrix& c) {
    core::GimbalOffsets g;
    g.pan_zero_rad = sd(c, core::kPanZero);
    g.tilt_zero_rad = sd(c, core::kTiltZero);
    g.pan_axis_tilt_x_rad = sd(c, core::kPanAxisTiltX);
    g.pan_axis_tilt_y_rad = sd(c, core::kPanAxisTiltY);
    g.tilt_axis_skew_rad = sd(c, core::kTiltAxisSkew);
    g.camera_offset_m = {sd(c, core::kCameraOffsetX), sd(c, core::kCameraOffsetY),
                         sd(c, core::kCameraOffsetZ)};
    g.camera_roll_rad = sd(c, core::kCameraRoll);
    g.camera_pitch_rad = sd(c, core::kCameraPitch);
    g.camera_yaw_rad = sd(c, core::kCameraYaw);
    return g;
  };
  out.master_offsets = offsets(moff);
  out.slave_offsets = offsets(soff);
  out.slave_base_position_m = {sd(st, 0), sd(st, 1), sd(st, 2)};
  // Parameters whose sigma is still most of their prior's: the prior, not the data, set them.
  const RigFitOptions& o = fp.o;
  constexpr double kSetByPriorFraction = 0.8;
  auto flag = [&](const std::string& name, double sigma, double prior_sigma) {
    if (sigma > 0 && prior_sigma > 0 && sigma >= kSetByPriorFraction * prior_sigma)
      out.set_by_prior.push_back(name);
  };
  for (const auto& [c, who] : {std::pair{&moff, "master"}, std::pair{&soff, "slave"}}) {
    const std::vector<std::string> names = coordinate_names(who, kOffsets);
    for (int i = 0; i < kOffsets; ++i) {
      const bool position =
          i == core::kCameraOffsetX || i == core::kCameraOffsetY || i == core::kCameraOffsetZ;
      flag(names[static_cast<size_t>(i)], sd(*c, i),
           position                ? o.offset_position_sigma_m
           : i == core::kCameraYaw ? o.camera_yaw_sigma_rad
                                   : o.offset_angle_sigma_rad);
    }
  }
  for (int i = 0; i < 3; ++i) {
    flag(coordinate_names("slave base position", 3)[static_cast<size_t>(i)], sd(st, i),
         o.slave_base_sigma_m);
  }
  {
    const std::vector<std::string> names = coordinate_names("master camera", kIntrinsics);
    for (int i = 0; i < kIntrinsics; ++i) {
      double prior = 0.0;  // no prior: fx, fy, distortion free without a chessboard
      if (o.intrinsics_prior) {
        const IntrinsicsPrior& p = *o.intrinsics_prior;
        prior = i <= kFy   ? p.focal_sigma_px
                : i <= kCy ? p.principal_point_sigma_px
                           : p.distortion_sigma;
      } else if (i == kCx || i == kCy) {
        prior = kPrincipalPointLooseSigmaPx;
      }
      flag(names[static_cast<size_t>(i)], sd(intr, i), prior);
    }
  }
  out.slave_base_rotation_rad = {sd(sq, 0), sd(sq, 1), sd(sq, 2)};
  out.corr_cy_master_tilt_zero =
      corr(intr_moff(kCy, core::kTiltZero), sd(intr, kCy), sd(moff, core::kTiltZero));
  out.corr_cx_master_camera_yaw =
      corr(intr_moff(kCx, core::kCameraYaw), sd(intr, kCx), sd(moff, core::kCameraYaw));
  if (surveyed) {
    const Matrix wq = block(s.world_q, s.world_q);
    const Matrix moff_wq = block(s.master_off, s.world_q);
    out.world_rotation_rad = {sd(wq, 0), sd(wq, 1), sd(wq, 2)};
    // ENU from the slave base = (ENU from the fit's frame) x (fit's frame from the slave base):
    // for the small rotations between the two frames their z angles add.
    const Matrix sq_wq = block(s.slave_q, s.world_q);
    out.slave_heading_rad = std::sqrt(std::max(wq(2, 2) + sq(2, 2) + 2.0 * sq_wq(2, 2), 0.0));
    out.corr_master_camera_yaw_heading =
        corr(moff_wq(core::kCameraYaw, 2), sd(moff, core::kCameraYaw), sd(wq, 2));
  }
  return out;
}

}  // namespace

void RigFitOptions::check() const {
  auto require = [](bool ok, const char* what) {
    if (!ok) throw std::invalid_argument(std::string("RigFitOptions.") + what);
  };
  require(master_width > 0 && master_height > 0, "master_width/height must be > 0");
  require(master_pinhole_guess.fx > 0 && master_pinhole_guess.fy > 0,
          "master_pinhole_guess focal lengths must be > 0");
  require(slave_base_guess_m.allFinite(), "slave_base_guess_m must be finite");
  require(baseline_m > 0 && baseline_sigma_m > 0 && slave_base_sigma_m > 0,
          "baseline_m, baseline_sigma_m, slave_base_sigma_m must be > 0");
  require(master_pixel_sigma_px > 0 && slave_angle_sigma_rad > 0 && plane_sigma_m > 0,
          "measurement sigmas must be > 0");
  require(offset_angle_sigma_rad > 0 && offset_position_sigma_m > 0 && camera_yaw_sigma_rad > 0,
          "offset sigmas must be > 0");
  require(huber_sigmas > 0, "huber_sigmas must be > 0");
  require(offset_use == OffsetUse::kIgnore || slave_focal_px > 0,
          "slave_focal_px must be > 0 to fold offsets");
  require(min_points >= 4, "min_points must be >= 4");
  require(max_iterations > 0, "max_iterations must be > 0");
  require(!plane_distance_prior_m || (*plane_distance_prior_m > 0 && plane_distance_sigma_m > 0),
          "plane_distance_prior_m and plane_distance_sigma_m must be > 0");
  if (plane_orientation_prior) {
    require(plane_orientation_prior->sigma_rad > 0 && plane_orientation_prior->axis.allFinite() &&
                plane_orientation_prior->axis.norm() > 0,
            "plane_orientation_prior needs sigma_rad > 0 and a finite non-zero axis");
    require(plane_residuals, "plane_orientation_prior needs plane_residuals (a calibration plane)");
  }
  if (intrinsics_prior) {
    require(intrinsics_prior->focal_sigma_px > 0 &&
                intrinsics_prior->principal_point_sigma_px > 0 &&
                intrinsics_prior->distortion_sigma > 0,
            "intrinsics_prior sigmas must be > 0");
  }
}

RigFitResult fit_rig_model(std::span<const Correspondence> data, const RigFitOptions& o) {
  o.check();
  const auto start = std::chrono::steady_clock::now();
  RigFitResult result;
  if (std::string err = check_data(data, o); !err.empty()) {
    result.error = err;
    return result;
  }
  // The surveyed points' sightings join the correspondences, each a point of its own.
  const std::span<const Correspondence> measured = data;
  std::vector<Correspondence> with_survey(data.begin(), data.end());
  for (const SurveyedPoint& p : o.surveyed_points) {
    with_survey.push_back(p.sighting);
    with_survey.back().point_id = -1;
  }
  const size_t first_surveyed = measured.size();
  data = with_survey;

  // ---- parameters and their starting values
  double intr[kIntrinsics] = {o.master_pinhole_guess.fx,
                              o.master_pinhole_guess.fy,
                              o.master_pinhole_guess.cx,
                              o.master_pinhole_guess.cy,
                              0,
                              0,
                              0,
                              0};
  if (o.intrinsics_prior) {
    const auto& p = *o.intrinsics_prior;
    const double v[kIntrinsics] = {p.pinhole.fx,    p.pinhole.fy,    p.pinhole.cx,
                                   p.pinhole.cy,    p.distortion.k1, p.distortion.k2,
                                   p.distortion.p1, p.distortion.p2};
    std::copy(v, v + kIntrinsics, intr);
  }
  double master_off[kOffsets] = {};
  double slave_off[kOffsets] = {};
  for (int i = 0; i < 3; ++i) {
    master_off[core::kCameraOffsetX + i] = o.master_camera_offset_guess_m[i];
    slave_off[core::kCameraOffsetX + i] = o.slave_camera_offset_guess_m[i];
  }
  double slave_q[4] = {0, 0, 0, 1};  // Eigen order x, y, z, w
  double slave_t[3] = {o.slave_base_guess_m.x(), o.slave_base_guess_m.y(),
                       o.slave_base_guess_m.z()};

  // Initial points: triangulate nominal rays, fit a plane, put the points on the plane.
  const double fpx = o.slave_focal_px;
  std::vector<Eigen::Vector3d> master_o(data.size()), master_d(data.size()), slave_d(data.size());
  std::vector<Eigen::Vector3d> init(data.size());
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  int triangulated = 0;
  for (size_t k = 0; k < data.size(); ++k) {
    const auto& c = data[k];
    const Eigen::Vector3d ray((c.master_pixel.x() - intr[kCx]) / intr[kFx],
                              (c.master_pixel.y() - intr[kCy]) / intr[kFy], 1.0);
    master_o[k] = Eigen::Vector3d::Zero();
    master_d[k] = (core::nominal_base_from_camera(c.master) * ray).normalized();
    slave_d[k] = core::nominal_direction(centred_slave_joints(c, fpx, o.offset_use));
  }
  if (!o.plane_residuals) {
    // Scenes with depth: start the slave base rotation from the rotation that best maps the slave
    // directions onto the master rays (Wahba's problem, SVD; parallax ignored), so that far
    // points triangulate from the start.
    Eigen::Matrix3d b = Eigen::Matrix3d::Zero();
    for (size_t k = 0; k < data.size(); ++k) b += master_d[k] * slave_d[k].transpose();
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(b, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d fix = Eigen::Matrix3d::Identity();
    fix(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
    const Eigen::Quaterniond q0(svd.matrixU() * fix * svd.matrixV().transpose());
    slave_q[0] = q0.x(), slave_q[1] = q0.y(), slave_q[2] = q0.z(), slave_q[3] = q0.w();
    for (auto& d : slave_d) d = q0 * d;
  }
  for (size_t k = 0; k < data.size(); ++k) {
    Eigen::Vector3d x;
    if (midpoint(master_o[k], master_d[k], o.slave_base_guess_m, slave_d[k], &x)) {
      init[k] = x;
      centroid += x;
      ++triangulated;
    } else {
      init[k] = Eigen::Vector3d::Constant(std::nan(""));
    }
  }
  if (triangulated < 3) {
    result.error = "rig model: fewer than 3 correspondences triangulate (rays parallel/diverging)";
    return result;
  }
  centroid /= triangulated;
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (const auto& x : init)
    if (x.allFinite()) scatter += (x - centroid) * (x - centroid).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(scatter);
  Eigen::Vector3d normal = es.eigenvectors().col(0);
  double dist = normal.dot(centroid);
  if (dist < 0) {
    normal = -normal;
    dist = -dist;
  }
  if (!(dist > 0.0)) {
    result.error = "rig model: the calibration plane passes through the master";
    return result;
  }
  double plane_w[3] = {normal.x() / dist, normal.y() / dist, normal.z() / dist};
  std::vector<Eigen::Vector3d> points(data.size());
  for (size_t k = 0; k < data.size(); ++k) {
    const double denom = normal.dot(master_d[k]);
    points[k] = denom > 0 ? master_d[k] * (dist / denom) : centroid;
    // Without the plane the triangulated point is the better start (scenes with depth); rays that
    // did not triangulate start at the median depth.
    if (!o.plane_residuals) {
      points[k] = init[k].allFinite() ? init[k] : master_d[k] * centroid.norm();
    }
  }
  // Surveyed points start at the survey (the fit's frame starts as ENU).
  for (size_t i = 0; i < o.surveyed_points.size(); ++i) {
    points[first_surveyed + i] = o.surveyed_points[i].enu_m;
  }

  // ---- solve, from more than one start
  FitState guess;
  std::copy(intr, intr + kIntrinsics, guess.intr);
  std::copy(master_off, master_off + kOffsets, guess.master_off);
  std::copy(slave_off, slave_off + kOffsets, guess.slave_off);
  std::copy(slave_q, slave_q + 4, guess.slave_q);
  std::copy(slave_t, slave_t + 3, guess.slave_t);
  std::copy(plane_w, plane_w + 3, guess.plane_w);
  guess.points = std::move(points);
  const FitProblem fp{data, o, shared_point_blocks(data), fpx, guess, first_surveyed};
  // Far points leave the camera centres, the camera yaw and the principal point nearly free
  // (docs/pointing-map.md, "Two starts"); from the plain start the solver can settle with them
  // far off (camera centres 0.3 m from the tilt axis, cost 10x the true solution's). The staged
  // start first solves with them held at the guess, then frees them. The lower final cost wins.
  FitState plain = guess;
  solve(fp, {}, &plain);
  FitState staged = guess;
  solve(fp, kStagedFixed, &staged);
  if (staged.summary.IsSolutionUsable()) solve(fp, {}, &staged);
  const bool staged_wins =
      staged.summary.IsSolutionUsable() &&
      (!plain.summary.IsSolutionUsable() || staged.summary.final_cost < plain.summary.final_cost);
  const FitState& best = staged_wins ? staged : plain;
  const ceres::Solver::Summary& summary = best.summary;
  result.iterations = static_cast<int>(summary.iterations.size());
  result.solver_report = summary.BriefReport();
  result.start = staged_wins ? "staged" : "plain";
  result.start_costs = {plain.summary.final_cost, staged.summary.final_cost};
  if (!summary.IsSolutionUsable()) {
    result.error = "rig model: Ceres found no usable solution: " + summary.message;
    return result;
  }
  const Eigen::Matrix3d world_from_fit =
      Eigen::Quaterniond(best.world_q[3], best.world_q[0], best.world_q[1], best.world_q[2])
          .normalized()
          .toRotationMatrix();
  result.world_from_fit = world_from_fit;
  const std::vector<size_t>& block_of = fp.block_of;
  const std::vector<char>& usable = fp.usable;

  // ---- build the model
  core::Pinhole ph{best.intr[kFx], best.intr[kFy], best.intr[kCx], best.intr[kCy], 0.0};
  core::BrownConrady bc;
  bc.k1 = best.intr[kK1];
  bc.k2 = best.intr[kK2];
  bc.p1 = best.intr[kP1];
  bc.p2 = best.intr[kP2];
  auto camera = std::make_shared<core::BrownConradyCamera>(o.master_width, o.master_height, ph, bc);
  auto to_offsets = [](const double* a) {
    core::GimbalOffsets g;
    g.pan_zero_rad = a[core::kPanZero];
    g.tilt_zero_rad = a[core::kTiltZero];
    g.pan_axis_tilt_x_rad = a[core::kPanAxisTiltX];
    g.pan_axis_tilt_y_rad = a[core::kPanAxisTiltY];
    g.tilt_axis_skew_rad = a[core::kTiltAxisSkew];
    g.camera_offset_m = {a[core::kCameraOffsetX], a[core::kCameraOffsetY], a[core::kCameraOffsetZ]};
    g.camera_roll_rad = a[core::kCameraRoll];
    g.camera_pitch_rad = a[core::kCameraPitch];
    g.camera_yaw_rad = a[core::kCameraYaw];
    return g;
  };
  // In ENU when surveyed points gave the rotation (identity otherwise).
  Eigen::Isometry3d world_from_fit_pose = Eigen::Isometry3d::Identity();
  world_from_fit_pose.linear() = world_from_fit;
  core::Rig rig;
  rig.master = core::GimbalKinematics(world_from_fit_pose, to_offsets(best.master_off));
  Eigen::Isometry3d world_from_slave_base = Eigen::Isometry3d::Identity();
  world_from_slave_base.linear() =
      Eigen::Quaterniond(best.slave_q[3], best.slave_q[0], best.slave_q[1], best.slave_q[2])
          .normalized()
          .toRotationMatrix();
  world_from_slave_base.translation() =
      Eigen::Vector3d(best.slave_t[0], best.slave_t[1], best.slave_t[2]);
  rig.slave = core::GimbalKinematics(world_from_fit_pose * world_from_slave_base,
                                     to_offsets(best.slave_off));
  core::Plane plane;
  const Eigen::Vector3d w(best.plane_w[0], best.plane_w[1], best.plane_w[2]);
  plane.normal = world_from_fit * w.normalized();
  plane.offset_m = 1.0 / w.norm();
  if (o.ground_plane) plane = *o.ground_plane;
  for (size_t i = 0; i < o.surveyed_points.size(); ++i) {
    result.survey_residuals_m.push_back(
        (world_from_fit * best.points[first_surveyed + i] - o.surveyed_points[i].enu_m).norm());
  }

  // Residual RMS at the solution (unweighted units).
  double sm = 0, ss = 0;
  for (size_t k = 0; k < data.size(); ++k) {
    double r[2];
    MasterPixelCost mc{data[k].master, data[k].master_pixel, 1.0};
    if (!usable[block_of[k]]) continue;
    mc(best.intr, best.master_off, best.points[block_of[k]].data(), r);
    sm += r[0] * r[0] + r[1] * r[1];
    SlaveCost sc{data[k].slave, slave_offset_normalised(data[k], o, fpx), 1.0};
    sc(best.slave_q, best.slave_t, best.slave_off, best.points[block_of[k]].data(), r);
    ss += r[0] * r[0] + r[1] * r[1];
  }
  result.rms_master_px = std::sqrt(sm / (2.0 * data.size()));
  result.rms_slave_rad = std::sqrt(ss / (2.0 * data.size()));

  core::RigModel model(rig, camera, plane);
  core::RigErrorModel em;
  em.on_plane_rms_rad = evaluate_on_correspondences(model, measured, fpx, o.offset_use).rms_rad;
  em.off_plane_rms_rad = em.on_plane_rms_rad;
  result.map = std::make_shared<core::RigModel>(rig, camera, plane, em);
  result.fit_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  if (o.parameter_sigmas) result.sigmas = parameter_sigmas(fp, best);  // not in fit_ms
  return result;
}

}  // namespace ptz::calibration
