// ptztrack-bench pointing: the three pointing maps (core/pointing_map.hpp) fitted by
// calibration/pointing_fit on a synthetic rig with the published geometry (calibration/
// synthetic_rig.hpp), evaluated against the truth on and off the calibration plane, with and
// without a range estimate (sigma 5%), plus a LUT grid-spacing sweep (memory, fit time).
#include <chrono>
#include <cmath>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "bench/bench.hpp"
#include "calibration/pointing_file.hpp"
#include "calibration/pointing_fit.hpp"
#include "calibration/synthetic_rig.hpp"
#include "core/angles.hpp"
#include "core/gimbal_impl.hpp"
#include "core/pointing_map.hpp"

namespace {

using namespace ptz;
using calibration::OffsetUse;
using nlohmann::json;

constexpr double kRangeSigmaFraction = 0.05;
constexpr double kRangeFactors[] = {1.0, 0.5, 0.8, 1.25, 2.0, 10.0};
constexpr double kGridSpacingsDeg[] = {1.0, 2.0, 5.0, 10.0};
constexpr double kRigGridDeg = 5.0;  // the RigModel is fitted on the 5 deg grid's data
// Timing: median over short chunks of queries, so that a chunk preempted by another process on a
// shared machine does not move the result.
constexpr size_t kTimingChunk = 64;
constexpr int kTimingChunks = 301;

struct ErrorRow {
  double factor;
  bool with_range;
  double rms_rad, max_rad;
  int failed;
};

struct EvalSets {
  // [factor index][with_range]
  std::vector<std::vector<calibration::EvalSample>> sets[2];
};

EvalSets make_eval_sets(const calibration::SyntheticRig& rig, int n, std::uint64_t seed) {
  EvalSets e;
  for (int wr = 0; wr < 2; ++wr) {
    for (double f : kRangeFactors) {
      std::mt19937_64 rng(seed + static_cast<std::uint64_t>(f * 1000) + 7 * wr);
      e.sets[wr].push_back(rig.eval_set(n, f, wr ? kRangeSigmaFraction : 0.0, rng));
    }
  }
  return e;
}

std::vector<ErrorRow> evaluate(const core::PointingMap& map, const calibration::SyntheticRig& rig,
                               const EvalSets& sets) {
  std::vector<ErrorRow> rows;
  for (int wr = 0; wr < 2; ++wr) {
    for (size_t fi = 0; fi < std::size(kRangeFactors); ++fi) {
      ErrorRow row{kRangeFactors[fi], wr == 1, 0, 0, 0};
      double sum_sq = 0;
      int n = 0;
      for (const auto& s : sets.sets[wr][fi]) {
        const core::PointingResult r = map.query(s.query);
        if (!r.usable()) {
          ++row.failed;
          continue;
        }
        const double e = rig.pointing_error_rad(r.slave, s.target_in_world);
        sum_sq += e * e;
        row.max_rad = std::max(row.max_rad, e);
        ++n;
      }
      row.rms_rad = n ? std::sqrt(sum_sq / n) : 0.0;
      rows.push_back(row);
    }
  }
  return rows;
}

double time_queries(const core::PointingMap& map, const std::vector<calibration::EvalSample>& s) {
  std::vector<double> per_chunk;
  per_chunk.reserve(kTimingChunks);
  for (int c = 0; c < kTimingChunks; ++c) {
    const size_t first = (static_cast<size_t>(c) * kTimingChunk) % s.size();
    const auto start = std::chrono::steady_clock::now();
    for (size_t k = 0; k < kTimingChunk; ++k) {
      const core::PointingResult r = map.query(s[(first + k) % s.size()].query);
      bench::do_not_optimize(r.slave.pan_rad);
    }
    const auto stop = std::chrono::steady_clock::now();
    per_chunk.push_back(std::chrono::duration<double, std::nano>(stop - start).count() /
                        static_cast<double>(kTimingChunk));
  }
  return bench::median(per_chunk);
}

json model_entry(const char* name, const char* recorded, bool noise, std::optional<double> grid,
                 double ns, std::size_t memory, double fit_ms, const std::vector<ErrorRow>& rows,
                 double ifov) {
  json m = {{"name", name},     {"recorded", recorded},         {"noise", noise},
            {"grid_deg", grid ? json(*grid) : json(nullptr)}, {"ns_per_query", ns},
            {"memory_bytes", memory}, {"fit_ms", fit_ms}};
  json errors = json::array();
  for (const auto& r : rows) {
    json e = {{"range_factor", r.factor},          {"with_range", r.with_range},
              {"rms_mrad", r.rms_rad * 1e3},       {"max_mrad", r.max_rad * 1e3},
              {"rms_slave_px", r.rms_rad / ifov},  {"max_slave_px", r.max_rad / ifov}};
    if (r.failed) e["failed"] = r.failed;
    errors.push_back(e);
  }
  m["errors"] = errors;
  return m;
}

// The frame the fit's gauge calls "world" for a gimbal: its base rotated by the pan-axis tilt and
// the pan zero (rig_fit.cpp fixes those at 0 and lets the base rotation absorb them).
Eigen::Matrix3d world_from_gauge(const core::GimbalKinematics& g) {
  const auto o = core::GimbalOffsetsT<double>::from(g.offsets());
  return g.world_from_base().linear() * core::base_from_pan_axis(o) *
         Eigen::AngleAxisd(g.offsets().pan_zero_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix();
}

// Fitted minus true parameters, both expressed in the fit's gauge (the master's pan-axis frame at
// pan zero): where the fit's error sits. Rotations as rotation vectors (fitted * true^-1) in mrad
// about the gauge's x (east), y (north, the line of sight) and z (up).
json fit_vs_truth(const core::RigModel& fitted, const core::Rig& truth, const core::Plane& plane) {
  const Eigen::Matrix3d gauge_from_world = world_from_gauge(truth.master).transpose();
  const Eigen::Matrix3d true_slave = gauge_from_world * world_from_gauge(truth.slave);
  const Eigen::Matrix3d fit_slave = world_from_gauge(fitted.rig().slave);
  const Eigen::AngleAxisd d(fit_slave * true_slave.transpose());
  const Eigen::Vector3d rot_mrad = d.angle() * d.axis() * 1e3;
  const Eigen::Vector3d t_err = fitted.rig().slave.world_from_base().translation() -
                                gauge_from_world * truth.slave.world_from_base().translation();
  const Eigen::Vector3d true_normal = gauge_from_world * plane.normal;
  const Eigen::Vector3d n = fitted.plane().normal;
  auto offsets = [](const core::GimbalOffsets& f, const core::GimbalOffsets& t) {
    // Camera pitch and tilt zero act about the same axis: compared as their difference.
    return json{
        {"tilt_zero_minus_pitch_mrad",
         ((f.tilt_zero_rad - f.camera_pitch_rad) - (t.tilt_zero_rad - t.camera_pitch_rad)) * 1e3},
        {"tilt_axis_skew_mrad", (f.tilt_axis_skew_rad - t.tilt_axis_skew_rad) * 1e3},
        {"camera_yaw_mrad", (f.camera_yaw_rad - t.camera_yaw_rad) * 1e3},
        {"camera_roll_mrad", (f.camera_roll_rad - t.camera_roll_rad) * 1e3},
        {"camera_offset_mm",
         {(f.camera_offset_m - t.camera_offset_m).x() * 1e3,
          (f.camera_offset_m - t.camera_offset_m).y() * 1e3,
          (f.camera_offset_m - t.camera_offset_m).z() * 1e3}}};
  };
  return {{"slave_base_rotation_mrad", {rot_mrad.x(), rot_mrad.y(), rot_mrad.z()}},
          {"slave_base_translation_mm", {t_err.x() * 1e3, t_err.y() * 1e3, t_err.z() * 1e3}},
          {"plane_tilt_mrad", std::atan2(n.cross(true_normal).norm(), n.dot(true_normal)) * 1e3},
          {"plane_offset_m", fitted.plane().offset_m - plane.offset_m},
          {"master", offsets(fitted.rig().master.offsets(), truth.master.offsets())},
          {"slave", offsets(fitted.rig().slave.offsets(), truth.slave.offsets())}};
}

double rms_at(const std::vector<ErrorRow>& rows, double factor, bool with_range) {
  for (const auto& r : rows)
    if (r.factor == factor && r.with_range == with_range) return r.rms_rad;
  return 0.0;
}

bench::SuiteResult run(const bench::SuiteArgs& args) {
  const int n_eval = args.quick ? 200 : 2000;
  bench::SuiteResult result;
  result.speed_axis = "ns per query";
  result.error_axis = "pointing error RMS (mrad)";
  json models = json::array();
  json variants = json::array();
  json summary = json::array();

  for (int noise = 0; noise < 2; ++noise) {
    for (OffsetUse use : {OffsetUse::kIgnore, OffsetUse::kFold}) {
      const char* recorded = use == OffsetUse::kIgnore ? "published" : "residual";
      calibration::SyntheticRigOptions ro;
      ro.noise = noise == 1;
      ro.seed = 11;
      const calibration::SyntheticRig rig(ro);
      const EvalSets sets = make_eval_sets(rig, n_eval, 1000 + noise);
      const double ifov = rig.slave_ifov_rad();
      const calibration::RigFitOptions rig_opts = rig.rig_fit_options(use, true);
      // The DirectionLut undistorts with the chessboard intrinsics (the same prior the RigModel
      // starts from), see docs/pointing-map.md.
      const auto chessboard = std::make_shared<core::BrownConradyCamera>(
          rig.master_camera().width(), rig.master_camera().height(),
          rig_opts.intrinsics_prior->pinhole, rig_opts.intrinsics_prior->distortion);

      std::vector<ErrorRow> hl5, rig_rows;
      for (double g : kGridSpacingsDeg) {
        if (args.quick && g < 2.0) continue;
        const core::LutGrid grid = rig.grid(g);
        std::mt19937_64 rng(ro.seed * 100 + static_cast<std::uint64_t>(g * 10) + noise);
        const auto data = rig.record(grid, rng);
        calibration::LutFitOptions lo = rig.lut_fit_options(grid, use);
        const auto hl = calibration::fit_homography_lut(data, lo);
        lo.master_camera = chessboard;
        const auto dl = calibration::fit_direction_lut(data, lo);
        if (!hl.ok() || !dl.ok()) {
          variants.push_back({{"error", hl.ok() ? dl.error : hl.error}});
          continue;
        }
        const auto hl_rows = evaluate(*hl.map, rig, sets);
        const auto dl_rows = evaluate(*dl.map, rig, sets);
        const double hl_ns = time_queries(*hl.map, sets.sets[0][0]);
        const double dl_ns = time_queries(*dl.map, sets.sets[0][0]);
        models.push_back(model_entry("HomographyLut", recorded, ro.noise, g, hl_ns,
                                     hl.map->memory_bytes(), hl.fit_ms, hl_rows, ifov));
        models.push_back(model_entry("DirectionLut", recorded, ro.noise, g, dl_ns,
                                     dl.map->memory_bytes(), dl.fit_ms, dl_rows, ifov));
        if (g == kRigGridDeg) hl5 = hl_rows;

        // Variants of the DirectionLut, same data: element-wise interpolation, raw pixels.
        core::DirectionLut elements(dl.map->grid(), dl.map->nodes(), dl.map->error_model(),
                                    core::DirectionLut::Interpolation::kElements, chessboard);
        lo.master_camera = nullptr;
        const auto raw = calibration::fit_direction_lut(data, lo);
        json v = {{"recorded", recorded},
                  {"noise", ro.noise},
                  {"grid_deg", g},
                  {"direction_interp_on_plane_rms_mrad", rms_at(dl_rows, 1.0, false) * 1e3},
                  {"elements_interp_on_plane_rms_mrad",
                   rms_at(evaluate(elements, rig, sets), 1.0, false) * 1e3},
                  {"elements_interp_ns_per_query", time_queries(elements, sets.sets[0][0])}};
        if (raw.ok()) {
          v["raw_pixels_on_plane_rms_mrad"] = rms_at(evaluate(*raw.map, rig, sets), 1.0, false) * 1e3;
        }
        variants.push_back(v);
        if (ro.noise) {
          const std::string series = std::string(recorded) + " ";
          result.points.push_back({series + "HomographyLut on plane", std::to_string(int(g)) + "deg",
                                   hl_ns, rms_at(hl_rows, 1.0, false) * 1e3});
          result.points.push_back({series + "DirectionLut on plane", std::to_string(int(g)) + "deg",
                                   dl_ns, rms_at(dl_rows, 1.0, false) * 1e3});
          result.points.push_back({series + "HomographyLut at 0.8x", std::to_string(int(g)) + "deg",
                                   hl_ns, rms_at(hl_rows, 0.8, true) * 1e3});
        }
      }

      // RigModel on the 5 deg grid's data.
      {
        const core::LutGrid grid = rig.grid(kRigGridDeg);
        std::mt19937_64 rng(ro.seed * 100 + static_cast<std::uint64_t>(kRigGridDeg * 10) + noise);
        const auto data = rig.record(grid, rng);
        const auto fit = calibration::fit_rig_model(data, rig_opts);
        if (!fit.ok()) {
          models.push_back({{"name", "RigModel"}, {"recorded", recorded}, {"noise", ro.noise},
                            {"error", fit.error}});
          continue;
        }
        rig_rows = evaluate(*fit.map, rig, sets);
        const double ns = time_queries(*fit.map, sets.sets[0][0]);
        const double ns_range = time_queries(*fit.map, sets.sets[1][0]);
        json m = model_entry("RigModel", recorded, ro.noise, std::nullopt, ns,
                             fit.map->memory_bytes(), fit.fit_ms, rig_rows, ifov);
        m["ns_per_query_with_range"] = ns_range;
        // Decomposition: the same targets with a perfect range (sigma 0) isolate the model error.
        json exact = json::array();
        for (size_t fi = 0; fi < std::size(kRangeFactors); ++fi) {
          double sum_sq = 0;
          int n = 0;
          // The error split into the slave's horizontal (pan) and vertical (tilt) directions:
          // a mean is a bias the fit's priors left (e.g. a translation across the line of sight).
          Eigen::Vector2d mean = Eigen::Vector2d::Zero(), sq = Eigen::Vector2d::Zero();
          for (auto s : sets.sets[1][fi]) {
            s.query.range = core::RangeEstimate{s.true_range_m, 0.0};
            const core::PointingResult r = fit.map->query(s.query);
            if (!r.usable()) continue;
            const double e = rig.pointing_error_rad(r.slave, s.target_in_world);
            sum_sq += e * e;
            ++n;
            const core::InverseResult want = rig.truth().slave.point_at(s.target_in_world, r.slave);
            if (!want.ok()) continue;
            const Eigen::Vector2d d(core::angle_diff(r.slave.pan_rad, want.joints.pan_rad) *
                                        std::cos(want.joints.tilt_rad),
                                    r.slave.tilt_rad - want.joints.tilt_rad);
            mean += d;
            sq += d.cwiseProduct(d);
          }
          if (n) {
            mean /= n;
            sq /= n;
          }
          exact.push_back(
              {{"range_factor", kRangeFactors[fi]},
               {"rms_mrad", n ? std::sqrt(sum_sq / n) * 1e3 : 0.0},
               {"mean_pan_tilt_mrad", {mean.x() * 1e3, mean.y() * 1e3}},
               {"rms_pan_tilt_mrad", {std::sqrt(sq.x()) * 1e3, std::sqrt(sq.y()) * 1e3}}});
        }
        m["errors_exact_range"] = exact;
        // The range-noise floor: the *true* rig (truth kinematics and lens) queried with the same
        // noisy ranges (sigma 5 %) — what no fitted model can beat; the fitted model's own error
        // adds to it in quadrature.
        const core::RigModel truth_model(rig.truth(), rig.master_camera_ptr(), fit.map->plane());
        const auto truth_rows = evaluate(truth_model, rig, sets);
        json floor = json::array();
        for (double f : kRangeFactors) {
          floor.push_back({{"range_factor", f}, {"rms_mrad", rms_at(truth_rows, f, true) * 1e3}});
        }
        m["errors_truth_model_with_range"] = floor;
        // The fitted calibration plane (true: normal (0, 1, 0), offset = plane distance). With
        // every point at one depth and a horizontal baseline a tilt of the plane about the
        // baseline and a roll of the slave base explain the data alike (docs/pointing-map.md).
        const Eigen::Vector3d n = fit.map->plane().normal;
        m["fitted_plane_normal"] = {n.x(), n.y(), n.z()};
        m["fitted_plane_offset_m"] = fit.map->plane().offset_m;
        core::Plane wall;  // the synthetic calibration plane, y = plane distance
        wall.normal = Eigen::Vector3d::UnitY();
        wall.offset_m = ro.plane_distance_m;
        m["fitted_minus_true"] = fit_vs_truth(*fit.map, rig.truth(), wall);
        m["fit_iterations"] = fit.iterations;
        m["fit_rms_master_px"] = fit.rms_master_px;
        m["fit_rms_slave_mrad"] = fit.rms_slave_rad * 1e3;
        models.push_back(m);
        if (ro.noise) {
          const std::string series = std::string(recorded) + " ";
          result.points.push_back({series + "RigModel on plane", "rig", ns,
                                   rms_at(rig_rows, 1.0, false) * 1e3});
          result.points.push_back({series + "RigModel at 0.8x with range", "rig", ns_range,
                                   rms_at(rig_rows, 0.8, true) * 1e3});
        }
      }
      // Off-plane ratio HomographyLut (5 deg, no range) / RigModel (with range).
      if (!hl5.empty() && !rig_rows.empty()) {
        json ratios = json::object();
        for (double f : kRangeFactors) {
          if (f == 1.0) continue;
          ratios[std::to_string(f).substr(0, 4)] =
              rms_at(hl5, f, false) / std::max(1e-12, rms_at(rig_rows, f, true));
        }
        summary.push_back({{"recorded", recorded},
                           {"noise", ro.noise},
                           {"homography_over_rig_with_range", ratios},
                           {"parallax_floor_at_0.5x_mrad",
                            ro.baseline_m * kRangeSigmaFraction / (0.5 * ro.plane_distance_m) * 1e3}});
      }
    }
  }
  // Model selection on the scene's own data (5 deg grid, residual recording, realistic errors).
  json selection;
  {
    calibration::SyntheticRigOptions ro;
    ro.seed = 11;
    const calibration::SyntheticRig rig(ro);
    const core::LutGrid grid = rig.grid(kRigGridDeg);
    std::mt19937_64 rng(4242);
    const auto data = rig.record(grid, rng);
    calibration::SelectionOptions so;
    so.slave_half_fov_rad = rig.slave_half_fov_rad();
    const auto cal = calibration::calibrate_pointing(data, rig.lut_fit_options(grid, OffsetUse::kFold),
                                                     rig.rig_fit_options(OffsetUse::kFold), so);
    selection = calibration::report_to_json(cal.report);
  }
  result.json = {{"suite", "pointing"},
                 {"selection_report", selection},
                 {"models", models},
                 {"direction_lut_variants", variants},
                 {"off_plane_summary", summary},
                 {"eval_queries_per_case", n_eval},
                 {"slave_urad_per_px", 1e6 * 5.5e-6 / 0.1}};
  return result;
}

}  // namespace

PTZ_BENCH_SUITE("pointing", "pointing maps: HomographyLut, DirectionLut, RigModel on a synthetic rig",
                run);
