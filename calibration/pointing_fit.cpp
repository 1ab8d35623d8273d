#include "calibration/pointing_fit.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <sstream>
#include <stdexcept>

#include "core/angles.hpp"

namespace ptz::calibration {
namespace {

using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point start) {
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

// Correspondences of each node (indices into data); error names the first bad node.
struct NodeGroups {
  std::vector<std::vector<int>> members;
  std::string error;
};

std::string deg_str(double rad) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3f", core::rad_to_deg(rad));
  return buf;
}

NodeGroups group_by_node(std::span<const Correspondence> data, const core::LutGrid& grid,
                         double tolerance_rad) {
  NodeGroups g;
  // Pure pan: every correspondence at one master tilt cannot fill a 2-D grid.
  if (!data.empty()) {
    double tmin = data[0].master.tilt_rad, tmax = tmin;
    for (const auto& c : data) {
      tmin = std::min(tmin, c.master.tilt_rad);
      tmax = std::max(tmax, c.master.tilt_rad);
    }
    if (tmax - tmin < grid.tilt_step_rad * 0.5) {
      g.error = "data from pure pan only: every correspondence has master tilt " + deg_str(tmin) +
                ".." + deg_str(tmax) + " deg; the grid needs " + std::to_string(grid.tilt_count) +
                " tilt rows " + deg_str(grid.tilt_step_rad) + " deg apart";
      return g;
    }
  }
  const NodeAssignment a = assign_nodes(data, grid, tolerance_rad);
  if (!a.error.empty()) {
    g.error = a.error;
    return g;
  }
  g.members.resize(static_cast<size_t>(grid.node_count()));
  for (size_t k = 0; k < data.size(); ++k) {
    g.members[static_cast<size_t>(a.node_of[k])].push_back(static_cast<int>(k));
  }
  for (int n = 0; n < grid.node_count(); ++n) {
    if (g.members[static_cast<size_t>(n)].empty()) {
      g.error = node_name(grid, n) + ": no correspondences (missing node)";
      return g;
    }
  }
  return g;
}

// Rotation whose third row is the unit vector m (so Q*m = +z).
Eigen::Matrix3d rotation_to_z(const Eigen::Vector3d& m) {
  const Eigen::Vector3d helper =
      std::abs(m.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  const Eigen::Vector3d a = helper.cross(m).normalized();
  const Eigen::Vector3d b = m.cross(a);
  Eigen::Matrix3d q;
  q.row(0) = a.transpose();
  q.row(1) = b.transpose();
  q.row(2) = m.transpose();
  return q;
}

}  // namespace

void LutFitOptions::check() const {
  grid.check();
  dlt.check();
  if (!(node_tolerance_rad > 0.0)) {
    throw std::invalid_argument("LutFitOptions.node_tolerance_rad must be > 0");
  }
  if (node_tolerance_rad >= 0.5 * std::min(grid.pan_step_rad, grid.tilt_step_rad)) {
    throw std::invalid_argument("LutFitOptions.node_tolerance_rad must be < half the grid step");
  }
  if (offset_use == OffsetUse::kFold && !(slave_focal_px > 0.0)) {
    throw std::invalid_argument("LutFitOptions.slave_focal_px must be > 0 to fold offsets");
  }
  if (baseline_m < 0.0 || plane_range_m < 0.0) {
    throw std::invalid_argument("LutFitOptions.baseline_m / plane_range_m must be >= 0");
  }
}

std::string node_name(const core::LutGrid& grid, int index) {
  const int i = index % grid.pan_count, j = index / grid.pan_count;
  return "node [i=" + std::to_string(i) + ", j=" + std::to_string(j) + "] (pan " +
         deg_str(core::wrap_pi(grid.pan_of(i))) + " deg, tilt " + deg_str(grid.tilt_of(j)) +
         " deg)";
}

NodeAssignment assign_nodes(std::span<const Correspondence> data, const core::LutGrid& grid,
                            double tolerance_rad) {
  NodeAssignment a;
  a.node_of.resize(data.size());
  for (size_t k = 0; k < data.size(); ++k) {
    const auto& c = data[k];
    if (!std::isfinite(c.master.pan_rad) || !std::isfinite(c.master.tilt_rad)) {
      a.error = "correspondence " + std::to_string(k) + ": master joints not finite";
      return a;
    }
    double rel = c.master.pan_rad - grid.pan_min_rad;
    rel -= 2 * core::kPi * std::floor(rel / (2 * core::kPi));
    int i = static_cast<int>(std::lround(rel / grid.pan_step_rad));
    if (grid.closes_pan()) i %= grid.pan_count;
    // A pan just below pan_min wraps to rel ~ 2*pi: the nearest column is then column 0.
    if (!grid.closes_pan() && i >= grid.pan_count &&
        2 * core::kPi - rel < rel - grid.pan_step_rad * (grid.pan_count - 1)) {
      i = 0;
      rel -= 2 * core::kPi;
    }
    const int j = static_cast<int>(std::lround((c.master.tilt_rad - grid.tilt_min_rad) /
                                               grid.tilt_step_rad));
    const double dpan = std::abs(core::angle_diff(c.master.pan_rad, grid.pan_of(i)));
    const double dtilt = std::abs(c.master.tilt_rad - grid.tilt_of(j));
    if (i < 0 || i >= grid.pan_count || j < 0 || j >= grid.tilt_count || dpan > tolerance_rad ||
        dtilt > tolerance_rad) {
      a.error = "correspondence " + std::to_string(k) + " (master pan " +
                deg_str(c.master.pan_rad) + " deg, tilt " + deg_str(c.master.tilt_rad) +
                " deg) is not within " + deg_str(tolerance_rad) + " deg of a grid node";
      return a;
    }
    a.node_of[k] = grid.index(i, j);
  }
  return a;
}

FitResult<core::HomographyLut> fit_homography_lut(std::span<const Correspondence> data,
                                                  const LutFitOptions& options) {
  options.check();
  const auto start = Clock::now();
  FitResult<core::HomographyLut> result;
  const NodeGroups groups = group_by_node(data, options.grid, options.node_tolerance_rad);
  if (!groups.error.empty()) {
    result.error = groups.error;
    return result;
  }
  std::vector<Eigen::Matrix3d> nodes(groups.members.size());
  std::vector<Eigen::Vector2d> src, dst;
  for (size_t n = 0; n < groups.members.size(); ++n) {
    src.clear();
    dst.clear();
    for (int k : groups.members[n]) {
      const auto& c = data[static_cast<size_t>(k)];
      const core::JointAngles s = centred_slave_joints(c, options.slave_focal_px, options.offset_use);
      src.push_back(c.master_pixel);
      // Pan relative to the master's pan: continuous across +-180 deg and nearly the same map at
      // every node, so element-wise interpolation between nodes stays consistent.
      dst.emplace_back(core::angle_diff(s.pan_rad, c.master.pan_rad), s.tilt_rad);
    }
    const DltResult dlt = fit_homography_dlt(src, dst, options.dlt);
    if (!dlt.ok()) {
      result.error = node_name(options.grid, static_cast<int>(n)) + ": " + dlt.reason;
      return result;
    }
    // Gauge h33 = 1: a pixel -> angle map is close to affine, so h33 dominates; reject otherwise.
    const Eigen::Matrix3d& h = dlt.dst_from_src;
    constexpr double kMinH33 = 1e-9;
    if (std::abs(h(2, 2)) < kMinH33) {
      result.error = node_name(options.grid, static_cast<int>(n)) +
                     ": homography has h33 ~ 0 (pixels map near infinity); cannot fix gauge";
      return result;
    }
    nodes[n] = h / h(2, 2);
  }
  core::LutErrorModel em;
  em.baseline_m = options.baseline_m;
  em.plane_range_m = options.plane_range_m;
  auto map = std::make_shared<core::HomographyLut>(options.grid, std::move(nodes), em);
  const OffsetUse use = options.offset_use;
  core::LutErrorModel fitted = em;
  fitted.on_plane_rms_rad = evaluate_on_correspondences(*map, data, options.slave_focal_px, use).rms_rad;
  result.map = std::make_shared<core::HomographyLut>(options.grid, map->nodes(), fitted);
  result.fit_ms = ms_since(start);
  return result;
}

FitResult<core::DirectionLut> fit_direction_lut(std::span<const Correspondence> data,
                                                const LutFitOptions& options) {
  options.check();
  const auto start = Clock::now();
  FitResult<core::DirectionLut> result;
  const NodeGroups groups = group_by_node(data, options.grid, options.node_tolerance_rad);
  if (!groups.error.empty()) {
    result.error = groups.error;
    return result;
  }
  std::vector<Eigen::Matrix3d> nodes(groups.members.size());
  std::vector<Eigen::Vector2d> src, dst;
  std::vector<Eigen::Vector3d> dirs;
  DltOptions dlt_options = options.dlt;
  if (options.master_camera) {
    // Sources are normalised image coordinates, not pixels: scale the spread threshold.
    dlt_options.min_src_spread /= options.master_camera->pinhole().fx;
  }
  for (size_t n = 0; n < groups.members.size(); ++n) {
    src.clear();
    dst.clear();
    dirs.clear();
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (int k : groups.members[n]) {
      const auto& c = data[static_cast<size_t>(k)];
      const core::JointAngles s = centred_slave_joints(c, options.slave_focal_px, options.offset_use);
      // Slave direction in the master's nominal camera frame of this correspondence.
      const Eigen::Vector3d d =
          core::nominal_base_from_camera(c.master).transpose() * core::nominal_direction(s);
      dirs.push_back(d);
      mean += d;
      if (options.master_camera) {
        const core::UnprojectResult u = options.master_camera->unproject(c.master_pixel);
        if (!u.ok()) {
          result.error = node_name(options.grid, static_cast<int>(n)) + ": correspondence " +
                         std::to_string(k) + " master pixel cannot be unprojected (" +
                         core::to_string(u.status) + ")";
          return result;
        }
        src.push_back(u.dir_in_camera.hnormalized());
      } else {
        src.push_back(c.master_pixel);
      }
    }
    const Eigen::Matrix3d q = rotation_to_z(mean.normalized());
    for (const auto& d : dirs) dst.push_back((q * d).hnormalized());
    const DltResult dlt = fit_homography_dlt(src, dst, dlt_options);
    if (!dlt.ok()) {
      result.error = node_name(options.grid, static_cast<int>(n)) + ": " + dlt.reason;
      return result;
    }
    // d ~ Q^T * H2 * (s, 1). With a camera, the unit ray x = (s, 1) * x_z with x_z > 0.
    Eigen::Matrix3d h = q.transpose() * dlt.dst_from_src;
    h /= h.norm();
    Eigen::Vector2d s_mean = Eigen::Vector2d::Zero();
    for (const auto& s : src) s_mean += s;
    s_mean /= static_cast<double>(src.size());
    if ((h * s_mean.homogeneous()).dot(mean) < 0.0) h = -h;  // sign gauge: d points forward
    nodes[n] = h;
  }
  core::LutErrorModel em;
  em.baseline_m = options.baseline_m;
  em.plane_range_m = options.plane_range_m;
  core::DirectionLut map(options.grid, nodes, em, options.interpolation, options.master_camera);
  em.on_plane_rms_rad =
      evaluate_on_correspondences(map, data, options.slave_focal_px, options.offset_use).rms_rad;
  result.map = std::make_shared<core::DirectionLut>(options.grid, std::move(nodes), em,
                                                    options.interpolation, options.master_camera);
  result.fit_ms = ms_since(start);
  return result;
}

ResidualStats evaluate_on_correspondences(const core::PointingMap& map,
                                          std::span<const Correspondence> data,
                                          double slave_focal_px, OffsetUse use,
                                          std::span<const double> ranges_m) {
  ResidualStats st;
  double sum_sq = 0.0;
  for (size_t k = 0; k < data.size(); ++k) {
    const auto& c = data[k];
    core::PointingQuery q;
    q.master = c.master;
    q.master_pixel = c.master_pixel;
    q.slave_current = c.slave;
    if (k < ranges_m.size() && ranges_m[k] > 0.0) q.range = core::RangeEstimate{ranges_m[k], 0.0};
    const core::PointingResult r = map.query(q);
    if (!r.usable()) {
      ++st.failed;
      continue;
    }
    const core::JointAngles want = centred_slave_joints(c, slave_focal_px, use);
    const double e =
        core::angle_between(core::nominal_direction(r.slave), core::nominal_direction(want));
    sum_sq += e * e;
    st.max_rad = std::max(st.max_rad, e);
    ++st.count;
  }
  st.rms_rad = st.count > 0 ? std::sqrt(sum_sq / st.count) : 0.0;
  return st;
}

void SelectionOptions::check() const {
  if (folds < 2) throw std::invalid_argument("SelectionOptions.folds must be >= 2");
  if (!(budget() > 0.0)) {
    throw std::invalid_argument(
        "SelectionOptions: budget_rad or slave_half_fov_rad * budget_fraction_of_half_fov must be > 0");
  }
}

std::vector<int> cross_validation_folds(std::span<const Correspondence> data,
                                        const core::LutGrid& grid, double node_tolerance_rad,
                                        int folds) {
  std::vector<int> fold(data.size(), 0);
  const NodeAssignment a = assign_nodes(data, grid, node_tolerance_rad);
  std::vector<int> seen(static_cast<size_t>(std::max(grid.node_count(), 1)), 0);
  for (size_t k = 0; k < data.size(); ++k) {
    const int node = a.error.empty() ? a.node_of[k] : 0;
    fold[k] = seen[static_cast<size_t>(node)]++ % folds;
  }
  return fold;
}

std::vector<int> folds_by_point(std::span<const Correspondence> data, std::vector<int> folds) {
  std::map<int, int> fold_of_point;
  for (size_t k = 0; k < data.size(); ++k) {
    if (data[k].point_id < 0) continue;
    folds[k] = fold_of_point.try_emplace(data[k].point_id, folds[k]).first->second;
  }
  return folds;
}

const core::PointingMap* PointingCalibration::selected() const {
  switch (report.recommended) {
    case core::PointingModelKind::kHomographyLut: return homography_lut.get();
    case core::PointingModelKind::kDirectionLut: return direction_lut.get();
    case core::PointingModelKind::kRigModel: return rig_model.get();
  }
  return nullptr;
}

namespace {

template <typename FitFn>
void cross_validate(std::span<const Correspondence> data, const std::vector<int>& fold, int folds,
                    double slave_focal_px, OffsetUse use, FitFn&& fit, ModelCandidate* cand,
                    std::span<const double> ranges) {
  double sum_sq = 0.0;
  for (int f = 0; f < folds; ++f) {
    std::vector<Correspondence> train, test;
    std::vector<double> test_ranges;
    for (size_t k = 0; k < data.size(); ++k) {
      (fold[k] == f ? test : train).push_back(data[k]);
      if (fold[k] == f && k < ranges.size()) test_ranges.push_back(ranges[k]);
    }
    auto fr = fit(std::span<const Correspondence>(train));
    if (!fr.ok()) {
      cand->error = "fold " + std::to_string(f) + ": " + fr.error;
      cand->held_out = {};
      return;
    }
    const ResidualStats st =
        evaluate_on_correspondences(*fr.map, test, slave_focal_px, use, test_ranges);
    sum_sq += st.rms_rad * st.rms_rad * st.count;
    cand->held_out.count += st.count;
    cand->held_out.failed += st.failed;
    cand->held_out.max_rad = std::max(cand->held_out.max_rad, st.max_rad);
  }
  if (cand->held_out.count > 0) cand->held_out.rms_rad = std::sqrt(sum_sq / cand->held_out.count);
}

// Range from the master camera of each correspondence's point: master ray and centred slave ray
// triangulated (closest approach) with `rig`; 0 where they do not meet in front of both.
std::vector<double> triangulated_ranges(std::span<const Correspondence> data, const core::RigModel& rig,
                                        double slave_focal_px, OffsetUse use) {
  std::vector<double> out(data.size(), 0.0);
  for (size_t k = 0; k < data.size(); ++k) {
    Eigen::Vector3d o1, d1;
    if (!rig.master_ray(data[k].master, data[k].master_pixel, &o1, &d1)) continue;
    const core::JointAngles s = centred_slave_joints(data[k], slave_focal_px, use);
    const Eigen::Isometry3d wc = rig.rig().world_from_slave_camera(s);
    const Eigen::Vector3d o2 = wc.translation(), d2 = wc.linear().col(2);
    const Eigen::Vector3d w = o1 - o2;
    const double b = d1.dot(d2), d = d1.dot(w), e = d2.dot(w), den = 1.0 - b * b;
    if (den < 1e-12) continue;
    const double s1 = (b * e - d) / den, s2 = (e - b * d) / den;
    if (s1 > 0 && s2 > 0) out[k] = s1;
  }
  return out;
}

}  // namespace

PointingCalibration calibrate_pointing(std::span<const Correspondence> data,
                                       const LutFitOptions& lut_options,
                                       const RigFitOptions& rig_options,
                                       const SelectionOptions& selection) {
  lut_options.check();
  rig_options.check();
  selection.check();
  PointingCalibration cal;
  CalibrationReport& rep = cal.report;
  rep.budget_rad = selection.budget();
  rep.correspondences = static_cast<int>(data.size());
  const double fpx = lut_options.slave_focal_px;
  const OffsetUse use = lut_options.offset_use;
  const std::vector<int> node_folds = cross_validation_folds(
      data, lut_options.grid, lut_options.node_tolerance_rad, selection.folds);
  const std::vector<int> point_folds = folds_by_point(data, node_folds);

  // The RigModel on all data first: with evaluate_with_range it measures every point's range.
  // Its sigmas when the caller asks (rig_options.parameter_sigmas); the folds' fits never.
  RigFitOptions fold_options = rig_options;
  fold_options.parameter_sigmas = false;
  auto rm_fit = [&](std::span<const Correspondence> d) {
    RigFitResult r = fit_rig_model(d, fold_options);
    return static_cast<FitResult<core::RigModel>>(r);
  };
  RigFitResult rm_full_result = fit_rig_model(data, rig_options);
  rep.rig_sigmas = rm_full_result.sigmas;
  const auto rm_full = static_cast<FitResult<core::RigModel>>(std::move(rm_full_result));
  std::vector<double> ranges;
  if (selection.evaluate_with_range && rm_full.ok()) {
    ranges = triangulated_ranges(data, *rm_full.map, fpx, use);
  }

  auto fill = [&](ModelCandidate& cand, const auto& full, auto&& fit,
                  const std::vector<int>& fold) {
    cand.fit_ms = full.fit_ms;
    if (!full.ok()) {
      cand.error = full.error;
      return;
    }
    cand.fitted = true;
    cand.memory_bytes = full.map->memory_bytes();
    cand.training = evaluate_on_correspondences(*full.map, data, fpx, use, ranges);
    cross_validate(data, fold, selection.folds, fpx, use, fit, &cand, ranges);
    cand.within_budget = cand.error.empty() && cand.held_out.count > 0 &&
                         cand.held_out.rms_rad <= rep.budget_rad;
  };

  ModelCandidate hl;
  hl.kind = core::PointingModelKind::kHomographyLut;
  auto hl_fit = [&](std::span<const Correspondence> d) { return fit_homography_lut(d, lut_options); };
  const auto hl_full = hl_fit(data);
  cal.homography_lut = hl_full.map;
  fill(hl, hl_full, hl_fit, node_folds);

  ModelCandidate dl;
  dl.kind = core::PointingModelKind::kDirectionLut;
  auto dl_fit = [&](std::span<const Correspondence> d) { return fit_direction_lut(d, lut_options); };
  const auto dl_full = dl_fit(data);
  cal.direction_lut = dl_full.map;
  fill(dl, dl_full, dl_fit, node_folds);

  ModelCandidate rm;
  rm.kind = core::PointingModelKind::kRigModel;
  cal.rig_model = rm_full.map;
  fill(rm, rm_full, rm_fit, point_folds);

  rep.candidates = {hl, dl, rm};
  const ModelCandidate* best = nullptr;
  for (const auto& c : rep.candidates) {
    if (c.within_budget) {
      best = &c;
      break;
    }
  }
  std::ostringstream why;
  if (best) {
    rep.recommended_within_budget = true;
    why << core::to_string(best->kind) << " is the simplest model whose held-out RMS "
        << best->held_out.rms_rad * 1e3 << " mrad is within the budget " << rep.budget_rad * 1e3
        << " mrad";
  } else {
    for (const auto& c : rep.candidates) {
      if (c.fitted && c.error.empty() && (!best || c.held_out.rms_rad < best->held_out.rms_rad)) {
        best = &c;
      }
    }
    if (best) {
      why << "no model within the budget " << rep.budget_rad * 1e3 << " mrad; "
          << core::to_string(best->kind) << " has the lowest held-out RMS "
          << best->held_out.rms_rad * 1e3 << " mrad";
    } else {
      why << "no model could be fitted";
    }
  }
  if (best) rep.recommended = best->kind;
  rep.reason = why.str();
  return cal;
}

}  // namespace ptz::calibration
