#include "calibration/check_session.hpp"

#include <algorithm>
#include <cmath>

#include "calibration/plot.hpp"
#include "calibration/pointing_file.hpp"
#include "calibration/session_common.hpp"
#include "core/angles.hpp"

namespace ptz::calibration {
namespace {
constexpr double kStoredErrorFactor = 1.5;
}  // namespace

void CheckOptions::check() const {
  if (calibration_file.empty()) throw SessionError("check: --calibration is required");
  if (out_dir.empty()) throw SessionError("check: --out is required");
  if (nodes < 1 || features_per_node < 1) throw SessionError("check: --nodes must be >= 1");
  if (!(drift_threshold_mrad > 0)) throw SessionError("check: --threshold-mrad must be > 0");
}

CheckResult run_check_session(RigDevices& devices, const RigNominal& nominal,
                              const CheckOptions& o) {
  o.check();
  LoadedPointing stored;
  try {
    stored = load_pointing_calibration(o.calibration_file);
  } catch (const std::exception& e) {
    throw SessionError(std::string("check: ") + e.what());
  }
  PairsOptions po = o.pairs;
  po.out_dir = o.out_dir;
  po.check();
  PairMeasurer measurer(devices, nominal, po);
  ensure_directory(o.out_dir);
  const double fpx = nominal.slave_pinhole.fx;
  const auto* rig = dynamic_cast<const core::RigModel*>(stored.map.get());

  // Nodes spread over the grid: centre first, then opposite corners.
  const core::LutGrid& g = po.grid;
  std::vector<std::pair<int, int>> picks = {{g.pan_count / 2, g.tilt_count / 2},
                                            {0, 0},
                                            {g.pan_count - 1, g.tilt_count - 1},
                                            {g.pan_count - 1, 0},
                                            {0, g.tilt_count - 1}};
  picks.resize(std::min<size_t>(picks.size(), static_cast<size_t>(o.nodes)));
  CheckResult res;
  nlohmann::json list = nlohmann::json::array();
  std::vector<double> errs, firsts, px, py, du, dv;
  std::vector<std::string> warnings;
  const double t0 = measurer.now_s();
  // One re-measured correspondence: `pointed` is where the stored calibration says the slave
  // must point, `want` where the measurement centred it.
  auto record = [&](const core::JointAngles& master, const Eigen::Vector2d& f,
                    const PairRecord& rec, const core::JointAngles& pointed,
                    const core::JointAngles& want) {
    const double e =
        core::angle_between(core::nominal_direction(pointed), core::nominal_direction(want));
    errs.push_back(e * 1e3);
    firsts.push_back(rec.first_offset_px);
    px.push_back(f.x());
    py.push_back(f.y());
    const Eigen::Vector2d arrow = pointing_error_px(pointed, want, fpx);
    du.push_back(arrow.x());
    dv.push_back(arrow.y());
    list.push_back({{"master", joints_json(master)},
                    {"master_pixel", {f.x(), f.y()}},
                    {"slave", joints_json(rec.c.slave)},
                    {"slave_offset_px", {rec.c.slave_offset_px.x(), rec.c.slave_offset_px.y()}},
                    {"drift_mrad", e * 1e3},
                    {"first_pointing_offset_px", rec.first_offset_px},
                    {"quality", rec.c.quality}});
  };
  // With reference pairs the same world points are measured again: the slave angles that centre
  // each must not have moved. Without them the stored model points with the range triangulated
  // from the new measurement itself, which absorbs any drift along the epipolar direction (a
  // slave pan slip with a level baseline, towards nearer ranges).
  const bool by_reference = !stored.reference_pairs.empty();
  std::vector<std::vector<Correspondence>> reference_nodes =
      group_by_master_node(stored.reference_pairs);
  if (reference_nodes.size() > static_cast<size_t>(o.nodes)) reference_nodes.resize(o.nodes);
  for (const auto& node : reference_nodes) {
    cv::Mat grey;
    core::JointAngles master;
    measurer.master_to(node.front().master, &grey, &master);
    for (size_t k = 0; k < node.size() && k < static_cast<size_t>(o.features_per_node); ++k) {
      const Correspondence& ref = node[k];
      const auto f = measurer.same_direction_pixel(ref.master, ref.master_pixel, master);
      if (!f) {
        warnings.push_back("reference pair outside the master image after the re-slew");
        continue;
      }
      const core::JointAngles stored_slave = centred_slave_joints(ref, fpx, OffsetUse::kFold);
      std::string why;
      const auto rec = measurer.measure(grey, master, *f, stored_slave, &why);
      if (!rec) {
        warnings.push_back(why);
        continue;
      }
      record(master, *f, *rec, stored_slave, centred_slave_joints(rec->c, fpx, OffsetUse::kFold));
    }
  }
  for (const auto& [i, j] : picks) {
    if (by_reference) break;
    const core::JointAngles target{g.pan_of(i), g.tilt_of(j)};
    cv::Mat grey;
    core::JointAngles master;
    measurer.master_to(target, &grey, &master);
    std::vector<Eigen::Vector2d> feats = pick_features(grey, po);
    // Spread: every k-th feature.
    std::vector<Eigen::Vector2d> chosen;
    const size_t step =
        std::max<size_t>(1, feats.size() / static_cast<size_t>(o.features_per_node));
    for (size_t k = 0; k < feats.size() && chosen.size() < static_cast<size_t>(o.features_per_node);
         k += step)
      chosen.push_back(feats[k]);
    for (const auto& f : chosen) {
      core::PointingQuery q;
      q.master = master;
      q.master_pixel = f;
      const core::PointingResult first = stored.map->query(q);
      const core::JointAngles guess =
          first.usable() ? first.slave : measurer.predict_nominal(master, f);
      std::string why;
      auto rec = measurer.measure(grey, master, f, guess, &why);
      if (!rec) {
        warnings.push_back(why);
        continue;
      }
      // Stored model's pointing for this correspondence (with its range when it is a RigModel:
      // the ray pair triangulated with the stored rig).
      core::PointingQuery qq = q;
      qq.slave_current = rec->c.slave;
      const core::JointAngles want = centred_slave_joints(rec->c, fpx, OffsetUse::kFold);
      if (rig) {
        const RayPairRange range = ray_pair_range(*rig, master, f, want);
        if (range.ok && range.master_m > 0) qq.range = core::RangeEstimate{range.master_m, 0.0};
      }
      const core::PointingResult r = stored.map->query(qq);
      if (!r.usable()) {
        warnings.push_back(std::string("stored model cannot point there: ") +
                           core::to_string(r.status));
        continue;
      }
      record(master, f, *rec, r.slave, want);
    }
  }
  if (errs.size() < 3) {
    throw SessionError("check: only " + std::to_string(errs.size()) +
                       " correspondences could be re-measured (at least 3 needed)" +
                       (warnings.empty() ? "" : "; last: " + warnings.back()));
  }
  double s2 = 0;
  for (double e : errs) s2 += e * e;
  res.count = static_cast<int>(errs.size());
  res.rms_mrad = std::sqrt(s2 / errs.size());
  res.max_mrad = *std::max_element(errs.begin(), errs.end());
  std::vector<double> sorted = firsts;
  std::sort(sorted.begin(), sorted.end());
  res.first_pointing_offset_px_median = sorted[sorted.size() / 2];
  // The stored model's own held-out error is the floor: drift is what exceeds it clearly.
  double stored_mrad = 0.0;
  if (stored.report.contains("candidates")) {
    for (const auto& c : stored.report["candidates"]) {
      if (c.value("model", "") == core::to_string(stored.kind) && c.contains("held_out"))
        stored_mrad = c["held_out"].value("rms_mrad", 0.0);
    }
  }
  // Against reference pairs the floor is the measurement's repeatability, not the model's error.
  const double limit = by_reference
                           ? o.drift_threshold_mrad
                           : std::max(o.drift_threshold_mrad, kStoredErrorFactor * stored_mrad);
  res.drifted = res.rms_mrad > limit;
  res.report = {
      {"session", "check"},
      {"created_utc", utc_now_iso8601()},
      {"rig", nominal.rig_name},
      {"calibration_file", o.calibration_file},
      {"model", core::to_string(stored.kind)},
      {"count", res.count},
      {"drift_rms_mrad", res.rms_mrad},
      {"drift_max_mrad", res.max_mrad},
      {"threshold_mrad", o.drift_threshold_mrad},
      {"stored_held_out_rms_mrad", stored_mrad},
      {"limit_mrad", limit},
      {"method", by_reference ? "reference pairs: the stored correspondences measured again"
                              : "stored model, range triangulated from the new measurement "
                                "(blind to drift along the epipolar direction; the file has no "
                                "reference pairs)"},
      {"rule", by_reference
                   ? "drifted when rms > threshold"
                   : "drifted when rms > max(threshold, 1.5 x the stored model's held-out rms)"},
      {"drifted", res.drifted},
      {"first_pointing_offset_px_median", res.first_pointing_offset_px_median},
      {"seconds", measurer.now_s() - t0},
      {"correspondences", list},
      {"warnings", warnings}};
  Plot p = master_image_plot("Drift of the stored calibration over the master image",
                             "arrows: stored model's pointing error in slave px x 10",
                             nominal.master_width, nominal.master_height);
  p.vector_scale = 10.0;
  PlotSeries s;
  s.x = px, s.y = py, s.dx = du, s.dy = dv;
  p.series.push_back(s);
  p.save_png(o.out_dir + "/drift.png");
  write_json_atomic(o.out_dir + "/report.json", res.report);
  return res;
}

}  // namespace ptz::calibration
