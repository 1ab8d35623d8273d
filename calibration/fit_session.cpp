#include "calibration/fit_session.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <set>

#include "calibration/intrinsics_session.hpp"
#include "calibration/plot.hpp"
#include "calibration/pointing_file.hpp"
#include "calibration/session_common.hpp"
#include "core/angles.hpp"

namespace ptz::calibration {
namespace {

// Reference pairs for `check` (PointingCalibration::reference_pairs): of the correspondences the
// fit kept, the measured ones (a linked observation repeats its point's slave measurement), at
// three master nodes spread over the session (first, middle, last), three per node spread across
// the image.
std::vector<Correspondence> pick_reference_pairs(const std::vector<Correspondence>& kept) {
  std::vector<Correspondence> measured;
  std::set<int> points;
  for (const auto& c : kept) {
    if (c.point_id < 0 || points.insert(c.point_id).second) measured.push_back(c);
  }
  const std::vector<std::vector<Correspondence>> nodes = group_by_master_node(measured);
  std::vector<Correspondence> out;
  if (nodes.empty()) return out;
  const std::set<size_t> picks = {0, nodes.size() / 2, nodes.size() - 1};
  for (size_t k : picks) {
    std::vector<Correspondence> n = nodes[k];
    std::sort(n.begin(), n.end(), [](const Correspondence& a, const Correspondence& b) {
      return a.master_pixel.x() < b.master_pixel.x();
    });
    const std::set<size_t> spread = {0, n.size() / 2, n.size() - 1};
    for (size_t i : spread) out.push_back(n[i]);
  }
  return out;
}

constexpr double kDepthRatio = 1.5;  // p90/p10 of the ranges above this: the scene has depth
constexpr double kOutlierFloorMrad = 3.0;
constexpr double kOutlierFactor = 5.0;

// A position in metres as a JSON [x, y, z] in millimetres.
nlohmann::json millimetres(const Eigen::Vector3d& m) {
  return {m.x() * 1e3, m.y() * 1e3, m.z() * 1e3};
}

nlohmann::json offsets_json(const core::GimbalOffsets& o) {
  return {{"pan_zero_mrad", o.pan_zero_rad * 1e3},
          {"tilt_zero_mrad", o.tilt_zero_rad * 1e3},
          {"pan_axis_tilt_mrad", {o.pan_axis_tilt_x_rad * 1e3, o.pan_axis_tilt_y_rad * 1e3}},
          {"tilt_axis_skew_mrad", o.tilt_axis_skew_rad * 1e3},
          {"camera_offset_mm", millimetres(o.camera_offset_m)},
          {"camera_yaw_pitch_roll_mrad",
           {o.camera_yaw_rad * 1e3, o.camera_pitch_rad * 1e3, o.camera_roll_rad * 1e3}}};
}

nlohmann::json gimbal_json(const core::GimbalKinematics& g) {
  const Eigen::Quaterniond q(g.world_from_base().linear());
  const Eigen::Vector3d t = g.world_from_base().translation();
  nlohmann::json j = offsets_json(g.offsets());
  j["world_from_base"] = {{"quaternion_wxyz", {q.w(), q.x(), q.y(), q.z()}},
                          {"translation_m", {t.x(), t.y(), t.z()}}};
  return j;
}

// report.json's rig_model_sigma: the 1-sigma of every fitted rig parameter.
nlohmann::json sigmas_json(const RigParameterSigmas& s) {
  if (!s.error.empty()) return {{"error", s.error}};
  auto mrad = [](const Eigen::Vector3d& r) {
    return nlohmann::json{1e3 * r.x(), 1e3 * r.y(), 1e3 * r.z()};
  };
  nlohmann::json slave = offsets_json(s.slave_offsets);
  slave["base_position_mm"] = millimetres(s.slave_base_position_m);
  slave["base_rotation_mrad"] = mrad(s.slave_base_rotation_rad);
  const auto& k = s.master_pinhole;
  const auto& d = s.master_distortion;
  return {{"note",
           "1-sigma from the Jacobian at the solution, priors included, scaled by "
           "sqrt(variance_factor) when above 1; 0: fixed (gauge) or held"},
          {"variance_factor", s.variance_factor},
          {"master_camera",
           {{"fx", k.fx},
            {"fy", k.fy},
            {"cx", k.cx},
            {"cy", k.cy},
            {"k1", d.k1},
            {"k2", d.k2},
            {"p1", d.p1},
            {"p2", d.p2}}},
          {"master", offsets_json(s.master_offsets)},
          {"slave", slave},
          {"world_rotation_mrad", mrad(s.world_rotation_rad)},
          {"slave_heading_mrad", 1e3 * s.slave_heading_rad},
          {"set_by_prior", s.set_by_prior},
          {"correlation",
           {{"master_cy_tilt_zero", s.corr_cy_master_tilt_zero},
            {"master_cx_camera_yaw", s.corr_cx_master_camera_yaw},
            {"master_camera_yaw_heading", s.corr_master_camera_yaw_heading}}}};
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[static_cast<size_t>(std::clamp(p, 0.0, 1.0) * (v.size() - 1))];
}

// Closest-approach range from the master camera (0 if the rays do not meet in front).
double triangulate_range(const core::RigModel& rig, const Correspondence& c, double fpx) {
  const RayPairRange r =
      ray_pair_range(rig, c.master, c.master_pixel, centred_slave_joints(c, fpx, OffsetUse::kFold));
  return r.ok && r.master_m > 0 && r.slave_m > 0 ? r.master_m : 0.0;
}

// Rejects data no model can use, with the reason.
void check_geometry(const std::vector<Correspondence>& data, const std::string& where) {
  // Master pixels on one line and the master never moving: every model is degenerate.
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const auto& c : data) mean += c.master_pixel;
  mean /= static_cast<double>(data.size());
  Eigen::Matrix2d s = Eigen::Matrix2d::Zero();
  double pan_min = 1e9, pan_max = -1e9, tilt_min = 1e9, tilt_max = -1e9;
  for (const auto& c : data) {
    s += (c.master_pixel - mean) * (c.master_pixel - mean).transpose();
    pan_min = std::min(pan_min, c.master.pan_rad);
    pan_max = std::max(pan_max, c.master.pan_rad);
    tilt_min = std::min(tilt_min, c.master.tilt_rad);
    tilt_max = std::max(tilt_max, c.master.tilt_rad);
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(s);
  const double ratio =
      std::sqrt(std::max(es.eigenvalues()(0), 0.0) / std::max(es.eigenvalues()(1), 1e-12));
  constexpr double kCollinear = 0.02;
  if (ratio < kCollinear) {
    char b[256];
    std::snprintf(b, sizeof b,
                  "%s: the %zu correspondences' master pixels are collinear (scatter axis ratio "
                  "%.4f < %.2f); no pointing model is determined",
                  where.c_str(), data.size(), ratio, kCollinear);
    throw SessionError(b);
  }
}

}  // namespace

void FitSessionOptions::check() const {
  if (pairs_file.empty()) throw SessionError("fit: --pairs is required");
  if (out_dir.empty()) throw SessionError("fit: --out is required");
  if (folds < 2) throw SessionError("fit: --folds must be >= 2");
  if (scene != "auto" && scene != "plane" && scene != "depth")
    throw SessionError("fit: --scene must be auto, plane or depth (got " + scene + ")");
  if (budget_mrad < 0) throw SessionError("fit: --budget-mrad must be >= 0");
  if (!(huber_sigmas > 0) || !(probe_huber_sigmas > 0))
    throw SessionError("fit: huber_sigmas and probe_huber_sigmas must be > 0");
  if (!(camera_offset_sigma_m > 0)) throw SessionError("fit: --camera-offset-sigma-mm must be > 0");
  if (!(camera_yaw_sigma_rad > 0)) throw SessionError("fit: --camera-yaw-sigma-mrad must be > 0");
  if (!master_camera_offset_m.allFinite() || !slave_camera_offset_m.allFinite())
    throw SessionError("fit: camera offsets must be finite");
}

FitSessionResult run_fit_session(const FitSessionOptions& o) {
  o.check();
  const PairsFile pf = read_pairs_file(o.pairs_file);
  // Landmarks: the command line's, else those the pairs session sighted.
  const std::vector<LandmarkSighting>& landmarks = o.landmarks.empty() ? pf.landmarks : o.landmarks;
  const std::string landmarks_from = o.landmarks.empty() ? "pairs.json" : "--landmark";
  const RigNominal& n = pf.nominal;
  std::vector<Correspondence> data;
  for (const auto& p : pf.pairs) data.push_back(p.c);
  if (static_cast<int>(data.size()) < o.min_correspondences) {
    throw SessionError("fit: " + o.pairs_file + ": " + std::to_string(data.size()) +
                       " correspondences, at least " + std::to_string(o.min_correspondences) +
                       " needed");
  }
  check_geometry(data, "fit: " + o.pairs_file);
  const std::string calibration_file =
      o.calibration_file.empty() ? o.out_dir + "/calibration.json" : o.calibration_file;
  const double fpx = n.slave_pinhole.fx;

  LutFitOptions lut;
  lut.grid = pf.grid;
  lut.offset_use = OffsetUse::kFold;
  lut.slave_focal_px = fpx;
  lut.baseline_m = n.slave_base_m.norm();

  RigFitOptions rig;
  rig.master_width = n.master_width;
  rig.master_height = n.master_height;
  rig.master_pinhole_guess = n.master_pinhole;
  nlohmann::json intrinsics_prior_json = "none: principal point loose (50 px), focal length free";
  if (!o.master_intrinsics.empty()) {
    const IntrinsicsFile f = read_intrinsics_yaml(o.master_intrinsics);
    IntrinsicsPrior prior;
    prior.pinhole = f.pinhole;
    prior.distortion = f.distortion;
    // The chessboard session's own sigmas when the file has them (one per group: the larger).
    if (f.sigma) {
      const auto& sd = *f.sigma;
      prior.focal_sigma_px = std::max(sd[0], sd[1]);
      prior.principal_point_sigma_px = std::max(sd[2], sd[3]);
      prior.distortion_sigma = std::max({sd[4], sd[5], sd[6], sd[7]});
    }
    constexpr double kMinimumPriorSigma = 1e-9;  // a zero sigma would be an infinite weight
    prior.focal_sigma_px = std::max(prior.focal_sigma_px, kMinimumPriorSigma);
    prior.principal_point_sigma_px = std::max(prior.principal_point_sigma_px, kMinimumPriorSigma);
    prior.distortion_sigma = std::max(prior.distortion_sigma, kMinimumPriorSigma);
    intrinsics_prior_json = {
        {"file", o.master_intrinsics},
        {"sigma_from", f.sigma ? "the file's std_deviations_intrinsics"
                               : "defaults (the file has no std_deviations_intrinsics)"},
        {"focal_sigma_px", prior.focal_sigma_px},
        {"principal_point_sigma_px", prior.principal_point_sigma_px},
        {"distortion_sigma", prior.distortion_sigma}};
    rig.intrinsics_prior = prior;
    rig.master_pinhole_guess = f.pinhole;
    lut.master_camera =
        std::make_shared<core::BrownConradyCamera>(f.width, f.height, f.pinhole, f.distortion);
  }
  rig.slave_base_guess_m = n.slave_base_m;
  rig.baseline_m = n.slave_base_m.norm();
  rig.baseline_sigma_m = o.baseline_sigma_m;
  rig.slave_base_sigma_m = o.slave_base_sigma_m;
  rig.master_pixel_sigma_px = 0.3;
  rig.slave_angle_sigma_rad = 0.5 / fpx;  // template match ~0.5 slave px
  rig.offset_use = OffsetUse::kFold;
  rig.slave_focal_px = fpx;
  rig.fit_tangential = true;
  rig.max_iterations = 200;
  rig.huber_sigmas = o.huber_sigmas;
  rig.offset_position_sigma_m = o.camera_offset_sigma_m;
  rig.camera_yaw_sigma_rad = o.camera_yaw_sigma_rad;
  rig.master_camera_offset_guess_m = o.master_camera_offset_m;
  rig.slave_camera_offset_guess_m = o.slave_camera_offset_m;
  rig.min_points = o.min_correspondences;
  // Landmarks sighted by both gimbals go into the fit as surveyed points (all or none).
  const bool surveyed = std::any_of(landmarks.begin(), landmarks.end(),
                                    [](const LandmarkSighting& l) { return l.slave.has_value(); });
  for (size_t i = 0; i < landmarks.size() && surveyed; ++i) {
    const LandmarkSighting& l = landmarks[i];
    if (!l.slave) {
      throw SessionError("fit: --landmark " + std::to_string(i + 1) +
                         " has no slave sighting: give it for every landmark or for none; " +
                         calibration_file + " left as it was");
    }
    SurveyedPoint p;
    p.sighting.master = l.master;
    p.sighting.master_pixel = l.pixel;
    p.sighting.slave = *l.slave;
    p.enu_m = l.enu_m;
    rig.surveyed_points.push_back(p);
  }

  // Scene: depth or one plane, by measurement (ranges triangulated by a depth fit).
  bool depth = o.scene == "depth";
  std::vector<double> ranges;
  nlohmann::json scene_json, probe_json;
  int outliers = 0, outlier_point_count = 0;
  double outlier_limit = 0.0;
  {
    RigFitOptions probe = rig;
    probe.plane_residuals = false;
    probe.huber_sigmas = o.probe_huber_sigmas;
    const RigFitResult r = fit_rig_model(data, probe);
    if (r.ok()) {
      for (const auto& c : data) {
        const double x = triangulate_range(*r.map, c, fpx);
        if (x > 0) ranges.push_back(x);
      }
    }
    // Outliers (a wrong match, a feature on an occlusion edge): pointing error of the probe fit,
    // with each pair's triangulated range, above max(kOutlierFloorMrad, kOutlierFactor x median).
    if (r.ok()) {
      std::vector<double> err(data.size(), 0.0);
      for (size_t k = 0; k < data.size(); ++k) {
        core::PointingQuery q;
        q.master = data[k].master;
        q.master_pixel = data[k].master_pixel;
        q.slave_current = data[k].slave;
        const double range = triangulate_range(*r.map, data[k], fpx);
        if (range > 0) q.range = core::RangeEstimate{range, 0.0};
        const auto res = r.map->query(q);
        const core::JointAngles want = centred_slave_joints(data[k], fpx, OffsetUse::kFold);
        err[k] = res.usable() ? core::angle_between(core::nominal_direction(res.slave),
                                                    core::nominal_direction(want)) *
                                    1e3
                              : 1e9;
      }
      const double limit = std::max(kOutlierFloorMrad, kOutlierFactor * percentile(err, 0.5));
      // An outlier takes its whole point with it: the records of one point share its slave
      // measurement, so either that match or a link is wrong, and the point's other records,
      // each triangulated to a range of its own, hide the error below the limit.
      std::set<int> outlier_points;
      for (size_t k = 0; k < data.size(); ++k) {
        if (err[k] > limit && data[k].point_id >= 0) outlier_points.insert(data[k].point_id);
      }
      std::vector<Correspondence> kept;
      for (size_t k = 0; k < data.size(); ++k) {
        if (err[k] <= limit && !outlier_points.contains(data[k].point_id)) kept.push_back(data[k]);
      }
      outliers = static_cast<int>(data.size() - kept.size());
      outlier_point_count = static_cast<int>(outlier_points.size());
      outlier_limit = limit;
      if (static_cast<int>(kept.size()) >= o.min_correspondences) data = std::move(kept);
    }
    const double p10 = percentile(ranges, 0.1), p90 = percentile(ranges, 0.9);
    probe_json = {
        {"ok", r.ok()},
        {"error", r.error},
        {"rms_master_px", r.rms_master_px},
        {"rms_slave_mrad", r.rms_slave_rad * 1e3},
        {"iterations", r.iterations},
        {"solver", r.solver_report},
        {"start", r.start},
        {"start_final_costs", {{"plain", r.start_costs[0]}, {"staged", r.start_costs[1]}}},
        {"triangulated", ranges.size()}};
    if (o.scene == "auto") depth = !ranges.empty() && p90 > kDepthRatio * p10;
    scene_json = {
        {"mode", o.scene},    {"has_depth", depth},
        {"range_p10_m", p10}, {"range_median_m", percentile(ranges, 0.5)},
        {"range_p90_m", p90}, {"rule", "depth when p90/p10 of the triangulated ranges > 1.5"}};
    lut.plane_range_m = percentile(ranges, 0.5);
  }
  rig.plane_residuals = !depth;
  if (depth && n.master_height_above_ground_m > 0) {
    core::Plane ground;  // z = -height in the master base frame (level mount)
    ground.normal = Eigen::Vector3d::UnitZ();
    ground.offset_m = -n.master_height_above_ground_m;
    rig.ground_plane = ground;
  }

  SelectionOptions sel;
  sel.folds = o.folds;
  sel.budget_rad = o.budget_mrad * 1e-3;
  sel.slave_half_fov_rad = 0.5 * std::min(n.slave_width, n.slave_height) / fpx;
  sel.evaluate_with_range = depth;

  rig.parameter_sigmas = true;  // report.json rig_model_sigma (the fit on all pairs only)
  PointingCalibration cal = calibrate_pointing(data, lut, rig, sel);
  bool any = false;
  std::string errors;
  for (const auto& c : cal.report.candidates) {
    any = any || (c.fitted && c.error.empty());
    if (!c.error.empty()) errors += std::string("\n  ") + core::to_string(c.kind) + ": " + c.error;
  }
  if (!any || !cal.selected()) {
    throw SessionError("fit: " + o.pairs_file + ": no pointing model could be fitted; " +
                       calibration_file + " left as it was" + errors);
  }
  cal.rig_name = n.rig_name;
  cal.created_utc = utc_now_iso8601();
  cal.source = o.pairs_file;
  cal.reference_pairs = pick_reference_pairs(data);

  // Heading: the fit's frame turned into ENU by the landmarks (before anything is written).
  nlohmann::json heading_json = {
      {"mode", "none"},
      {"frame",
       "master base (no north: azimuths are off by the master's pan zero; give --landmark)"}};
  if (!landmarks.empty() && !cal.rig_model) {
    throw SessionError("fit: --landmark needs a RigModel, and none was fitted; " +
                       calibration_file + " left as it was");
  }
  if (surveyed) {
    heading_json = {
        {"mode", "surveyed points in the fit"},
        {"frame", "ENU around the rig's surveyed point"},
        {"landmarks", landmarks.size()},
        {"landmarks_from", landmarks_from},
        {"landmark_error_after_mrad", landmark_ray_errors_mrad(*cal.rig_model, landmarks)}};
  } else if (!landmarks.empty()) {
    const HeadingFit h = fit_heading(*cal.rig_model, landmarks);
    cal.rig_model = rotate_world(*cal.rig_model, h.world_from_fit, rig.ground_plane);
    const Eigen::AngleAxisd aa(h.world_from_fit);
    const Eigen::Vector3d rv = aa.angle() * aa.axis();
    heading_json = {{"mode", h.mode},
                    {"frame", "ENU around the rig's surveyed point"},
                    {"landmarks", landmarks.size()},
                    {"landmarks_from", landmarks_from},
                    {"world_from_fit_rotation_mrad", {rv.x() * 1e3, rv.y() * 1e3, rv.z() * 1e3}},
                    {"landmark_error_before_mrad", h.before_mrad},
                    {"landmark_error_after_mrad", h.after_mrad}};
  }

  // Per-correspondence error of the selected model (with range for scenes with depth).
  const core::PointingMap& map = *cal.selected();
  std::vector<double> err_mrad, du, dv, pan_deg, tilt_deg, range_m, px, py;
  for (const auto& c : data) {
    core::PointingQuery q;
    q.master = c.master;
    q.master_pixel = c.master_pixel;
    q.slave_current = c.slave;
    double range = cal.rig_model ? triangulate_range(*cal.rig_model, c, fpx) : 0.0;
    if (depth && range > 0) q.range = core::RangeEstimate{range, 0.0};
    const auto r = map.query(q);
    if (!r.usable()) continue;
    const core::JointAngles want = centred_slave_joints(c, fpx, OffsetUse::kFold);
    const double e =
        core::angle_between(core::nominal_direction(r.slave), core::nominal_direction(want));
    err_mrad.push_back(e * 1e3);
    const Eigen::Vector2d arrow = pointing_error_px(r.slave, want, fpx);
    du.push_back(arrow.x());
    dv.push_back(arrow.y());
    pan_deg.push_back(core::rad_to_deg(c.master.pan_rad));
    tilt_deg.push_back(core::rad_to_deg(c.master.tilt_rad));
    range_m.push_back(range);
    px.push_back(c.master_pixel.x());
    py.push_back(c.master_pixel.y());
  }

  FitSessionResult result;
  result.scene_has_depth = depth;
  nlohmann::json rep = report_to_json(cal.report);
  nlohmann::json report = {
      {"session", "fit"},
      {"created_utc", cal.created_utc},
      {"rig", n.rig_name},
      {"pairs_file", o.pairs_file},
      {"calibration_file", calibration_file},
      {"scene", scene_json},
      {"depth_fit", probe_json},
      {"heading", heading_json},
      {"camera_offset_prior_mm",
       {{"master", millimetres(o.master_camera_offset_m)},
        {"slave", millimetres(o.slave_camera_offset_m)},
        {"sigma", 1e3 * o.camera_offset_sigma_m}}},
      {"camera_yaw_prior_mrad", {{"mean", 0.0}, {"sigma", 1e3 * o.camera_yaw_sigma_rad}}},
      {"master_intrinsics_prior", intrinsics_prior_json},
      {"huber_sigmas", {{"probe", o.probe_huber_sigmas}, {"models", o.huber_sigmas}}},
      {"outliers",
       {{"removed", outliers},
        {"points_removed", outlier_point_count},
        {"limit_mrad", outlier_limit},
        {"rule",
         "pointing error of a first RigModel fit above max(3 mrad, 5 x median); every record of "
         "a point with such a record"}}},
      {"selection", rep},
      {"selected_model", core::to_string(cal.report.recommended)},
      {"reference_pairs", cal.reference_pairs.size()},
      {"selected_error_mrad",
       {{"rms", 0.0},
        {"p90", percentile(err_mrad, 0.9)},
        {"max", err_mrad.empty() ? 0.0 : *std::max_element(err_mrad.begin(), err_mrad.end())}}},
      {"outputs",
       {"calibration.json", "report.json", "residuals.png", "error_vs_pan_tilt.png",
        "error_vs_range.png"}}};
  double s2 = 0;
  for (double e : err_mrad) s2 += e * e;
  report["selected_error_mrad"]["rms"] = err_mrad.empty() ? 0.0 : std::sqrt(s2 / err_mrad.size());
  if (cal.rig_model) {
    const auto& m = *cal.rig_model;
    const auto& k = m.master_camera().pinhole();
    nlohmann::json cam = {{"fx", k.fx}, {"fy", k.fy}, {"cx", k.cx}, {"cy", k.cy}};
    if (const auto* bc = dynamic_cast<const core::BrownConradyCamera*>(&m.master_camera())) {
      cam["k1"] = bc->distortion().k1, cam["k2"] = bc->distortion().k2;
      cam["p1"] = bc->distortion().p1, cam["p2"] = bc->distortion().p2;
    }
    report["rig_model"] = {{"master_camera", cam},
                           {"master", gimbal_json(m.rig().master)},
                           {"slave", gimbal_json(m.rig().slave)},
                           {"baseline_m", m.rig().baseline_m()}};
  }
  if (cal.report.rig_sigmas) report["rig_model_sigma"] = sigmas_json(*cal.report.rig_sigmas);

  ensure_directory(o.out_dir);
  {
    Plot p = master_image_plot(
        std::string("Residuals of ") + core::to_string(cal.report.recommended) +
            " over the master image",
        "arrows: slave pointing error in slave px x 10 (pan right, tilt up = arrow up)",
        n.master_width, n.master_height);
    p.vector_scale = 10.0;
    PlotSeries s;
    s.x = px, s.y = py, s.dx = du, s.dy = dv;
    p.series.push_back(s);
    p.save_png(o.out_dir + "/residuals.png");
  }
  {
    Plot p;
    p.title = "Pointing error against master pan and tilt";
    p.x_label = "master encoder angle (deg)";
    p.y_label = "error (mrad)";
    PlotSeries a, b;
    a.label = "vs master pan";
    a.x = pan_deg, a.y = err_mrad;
    b.label = "vs master tilt";
    b.colour = 1;
    b.x = tilt_deg, b.y = err_mrad;
    p.series = {a, b};
    p.save_png(o.out_dir + "/error_vs_pan_tilt.png");
  }
  {
    Plot p;
    p.title = "Pointing error against range";
    p.note = "range triangulated with the fitted RigModel (0: not triangulated)";
    p.x_label = "range from the master (m)";
    p.y_label = "error (mrad)";
    PlotSeries a;
    a.x = range_m, a.y = err_mrad;
    p.series = {a};
    p.save_png(o.out_dir + "/error_vs_range.png");
  }
  // Only now, with everything computed, replace the calibration file (atomically).
  try {
    save_pointing_calibration(cal, calibration_file);
  } catch (const std::exception& e) {
    throw SessionError(std::string("fit: ") + e.what());
  }
  write_json_atomic(o.out_dir + "/report.json", report);
  result.calibration = std::move(cal);
  result.report = std::move(report);
  return result;
}

}  // namespace ptz::calibration
