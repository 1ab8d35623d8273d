// ptztrack-calib: offline calibration sessions (docs/calibration.md).
//
//   ptztrack-calib intrinsics --images DIR --board 9x6 --square S --out DIR [--charuco ...]
//   ptztrack-calib zoom --step ENC=DIR ... [--holdout ENC=DIR ...] --board 9x6 --square S --out DIR
//   ptztrack-calib pairs (--sim SCENARIO.toml | --config rig.toml) --out DIR [--grid ...]
//                        [--manual] [--landmark E,N,U@PAN_DEG,TILT_DEG[@U_PX,V_PX] ...]
//   ptztrack-calib fit --pairs DIR/pairs.json --out DIR [--calibration FILE] [--truth-scenario S]
//                      [--landmark E,N,U@PAN_DEG,TILT_DEG@U_PX,V_PX ...]
//                      [--master-camera-offset-mm X,Y,Z] [--slave-camera-offset-mm X,Y,Z]
//                      [--camera-offset-sigma-mm S] [--camera-yaw-sigma-mrad S]
//   ptztrack-calib check (--sim S.toml | --config rig.toml) --calibration FILE --out DIR
//
// Exit status: 0 done, 2 bad input or a failed measurement (the message names what and where),
// 1 anything else. An existing calibration file is only replaced by a successful `fit`.
#include <glog/logging.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <iostream>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "calibration/check_session.hpp"
#include "calibration/fit_session.hpp"
#include "calibration/intrinsics_session.hpp"
#include "calibration/pairs_session.hpp"
#include "calibration/pointing_file.hpp"
#include "calibration/session_common.hpp"
#include "calibration/zoom_session.hpp"
#include "core/angles.hpp"
#ifdef PTZ_CALIB_HAVE_SIM
#include "calibration/app_sim_devices.hpp"
#endif
#ifdef PTZ_CALIB_HAVE_HARDWARE
#include "calibration/app_hardware_devices.hpp"
#endif

namespace {

using namespace ptz::calibration;

struct Args {
  std::multimap<std::string, std::string> values;
  bool has(const std::string& k) const { return values.count(k) > 0; }
  std::string get(const std::string& k, const std::string& def = "") const {
    auto it = values.find(k);
    return it == values.end() ? def : it->second;
  }
  std::vector<std::string> all(const std::string& k) const {
    std::vector<std::string> out;
    for (auto [a, b] = values.equal_range(k); a != b; ++a) out.push_back(a->second);
    return out;
  }
  double number(const std::string& k, double def) const {
    if (!has(k)) return def;
    try {
      size_t used = 0;
      const double v = std::stod(get(k), &used);
      if (used != get(k).size() || !std::isfinite(v)) throw std::invalid_argument("");
      return v;
    } catch (const std::exception&) {
      throw SessionError("--" + k + " " + get(k) + ": not a number");
    }
  }
};

const std::vector<std::string> kFlags = {"charuco", "help", "manual"};

// The options each session reads (docs/calibration.md). Any other --KEY is refused before the
// session starts: a mistyped option is an error, never silently ignored.
const std::vector<std::string> kGridOptions = {"grid",         "features",     "tolerance-px",
                                               "max-nodes",    "slew-timeout", "frame-timeout",
                                               "axis-timeout", "out"};
const std::vector<std::string> kRigOptions = {"sim",
                                              "config",
                                              "master-focal-guess",
                                              "rt-priority",
                                              "master-intrinsics",
                                              "slave-intrinsics",
                                              "slave-base",
                                              "master-height"};
std::vector<std::string> joined(std::initializer_list<std::vector<std::string>> parts) {
  std::vector<std::string> out = {"help"};
  for (const auto& p : parts) out.insert(out.end(), p.begin(), p.end());
  return out;
}
const std::map<std::string, std::vector<std::string>> kSessionOptions = {
    {"intrinsics",
     joined({{"images", "board", "square", "out", "charuco", "dictionary", "marker"}})},
    {"zoom", joined({{"board", "square", "out", "step", "holdout"}})},
    {"pairs", joined({kGridOptions, kRigOptions, {"landmark", "manual"}})},
    {"fit", joined({{"pairs", "out", "calibration", "master-intrinsics", "budget-mrad", "folds",
                     "scene", "landmark", "camera-offset-sigma-mm", "camera-yaw-sigma-mrad",
                     "master-camera-offset-mm", "slave-camera-offset-mm", "truth-scenario"}})},
    {"check", joined({kGridOptions, kRigOptions, {"calibration", "nodes", "threshold-mrad"}})},
};

void refuse_unknown_options(const std::string& session, const Args& a) {
  const auto it = kSessionOptions.find(session);
  if (it == kSessionOptions.end()) return;  // an unknown session is reported by main
  for (const auto& [key, value] : a.values) {
    if (std::find(it->second.begin(), it->second.end(), key) == it->second.end()) {
      throw SessionError("unknown option --" + key + " (docs/calibration.md lists " + session +
                         "'s options)");
    }
  }
}

Args parse(int argc, char** argv, int first) {
  Args a;
  for (int i = first; i < argc; ++i) {
    std::string k = argv[i];
    if (k.rfind("--", 0) != 0) throw SessionError("unexpected argument " + k);
    k = k.substr(2);
    if (std::find(kFlags.begin(), kFlags.end(), k) != kFlags.end()) {
      a.values.emplace(k, "1");
      continue;
    }
    if (i + 1 >= argc) throw SessionError("--" + k + " needs a value");
    a.values.emplace(k, argv[++i]);
  }
  return a;
}

void board(const Args& a, int* cols, int* rows) {
  const std::string b = a.get("board", "9x6");
  if (std::sscanf(b.c_str(), "%dx%d", cols, rows) != 2)
    throw SessionError("--board " + b + ": expected CxR, e.g. 9x6");
}

void usage() {
  std::cerr
      << "usage: ptztrack-calib intrinsics|zoom|pairs|fit|check [options] (docs/calibration.md)\n";
}

int cmd_intrinsics(const Args& a) {
  IntrinsicsOptions o;
  o.images_dir = a.get("images");
  board(a, &o.board_cols, &o.board_rows);
  o.square_size = a.number("square", 1.0);
  o.out_dir = a.get("out");
  if (a.has("charuco")) o.board = BoardKind::kCharuco;
  if (a.has("dictionary")) o.charuco_dictionary = a.get("dictionary");
  if (a.has("marker")) o.charuco_marker_size = a.number("marker", 0.0);
  const IntrinsicsResult r = run_intrinsics_session(o);
  const auto& j = r.report;
  std::printf("intrinsics: %d views used, %zu rejected; rms %.4f px\n", j["views_used"].get<int>(),
              j["views_rejected"].size(), r.rms_px);
  std::printf("fx %.3f +- %.3f  fy %.3f +- %.3f  cx %.3f +- %.3f  cy %.3f +- %.3f (px)\n",
              j["fx"].get<double>(), j["sigma"]["fx"].get<double>(), j["fy"].get<double>(),
              j["sigma"]["fy"].get<double>(), j["cx"].get<double>(), j["sigma"]["cx"].get<double>(),
              j["cy"].get<double>(), j["sigma"]["cy"].get<double>());
  std::printf(
      "coverage %.0f %%; wrote %s/intrinsics.yaml, report.json, coverage.png, per_view_error.png\n",
      100 * r.coverage_fraction, o.out_dir.c_str());
  return 0;
}

std::vector<std::pair<double, std::string>> steps(const Args& a, const std::string& key) {
  std::vector<std::pair<double, std::string>> out;
  for (const auto& s : a.all(key)) {
    const auto eq = s.find('=');
    if (eq == std::string::npos)
      throw SessionError("--" + key + " " + s + ": expected ENCODER=DIR");
    try {
      out.emplace_back(std::stod(s.substr(0, eq)), s.substr(eq + 1));
    } catch (const std::exception&) {
      throw SessionError("--" + key + " " + s + ": encoder is not a number");
    }
  }
  return out;
}

int cmd_zoom(const Args& a) {
  ZoomSessionOptions o;
  board(a, &o.board_cols, &o.board_rows);
  o.square_size = a.number("square", 1.0);
  o.out_dir = a.get("out");
  o.steps = steps(a, "step");
  o.holdout = steps(a, "holdout");
  const ZoomSessionResult r = run_zoom_session(o);
  std::printf("zoom: %zu steps fitted, %zu held out\n", o.steps.size(), o.holdout.size());
  for (const auto& h : r.report["held_out"]) {
    std::printf(
        "  held-out zoom %.3f: fx error %.3f %%, principal point error %.2f px, ray rms %.3f px\n",
        h["zoom_encoder"].get<double>(), 100 * h["fx_error_fraction"].get<double>(),
        h["principal_point_error_px"].get<double>(), h["reprojection_rms_px"].get<double>());
  }
  std::printf("wrote %s/zoom_lens.json, report.json, zoom.png\n", o.out_dir.c_str());
  return 0;
}

ptz::core::LutGrid grid_from(const Args& a, const ptz::core::LutGrid& def) {
  if (!a.has("grid")) return def;
  ptz::core::LutGrid g;
  double p0, ps, t0, ts;
  int pn, tn;
  const std::string s = a.get("grid");
  if (std::sscanf(s.c_str(), "%lf:%lf:%d,%lf:%lf:%d", &p0, &ps, &pn, &t0, &ts, &tn) != 6) {
    throw SessionError("--grid " + s + ": expected PAN0:STEP:N,TILT0:STEP:N in degrees");
  }
  g.pan_min_rad = ptz::core::deg_to_rad(p0);
  g.pan_step_rad = ptz::core::deg_to_rad(ps);
  g.pan_count = pn;
  g.tilt_min_rad = ptz::core::deg_to_rad(t0);
  g.tilt_step_rad = ptz::core::deg_to_rad(ts);
  g.tilt_count = tn;
  return g;
}

PairsOptions pairs_options(const Args& a) {
  PairsOptions o;
  ptz::core::LutGrid def;
  def.pan_min_rad = ptz::core::deg_to_rad(-40);
  def.pan_step_rad = ptz::core::deg_to_rad(20);
  def.pan_count = 5;
  def.tilt_min_rad = ptz::core::deg_to_rad(-8);
  def.tilt_step_rad = ptz::core::deg_to_rad(5);
  def.tilt_count = 3;
  o.grid = grid_from(a, def);
  o.features_per_node = static_cast<int>(a.number("features", 9));
  o.tolerance_px = a.number("tolerance-px", o.tolerance_px);
  o.max_nodes = static_cast<int>(a.number("max-nodes", 0));
  o.slew_timeout_s = a.number("slew-timeout", o.slew_timeout_s);
  o.frame_timeout_s = a.number("frame-timeout", o.frame_timeout_s);
  o.axis_timeout_s = a.number("axis-timeout", o.axis_timeout_s);
  o.out_dir = a.get("out");
  return o;
}

// --KEY X,Y,Z (three finite numbers in `unit`, nothing after them).
Eigen::Vector3d triple(const Args& a, const std::string& key, const std::string& unit) {
  Eigen::Vector3d v;
  char rest = 0;
  if (std::sscanf(a.get(key).c_str(), "%lf,%lf,%lf%c", &v.x(), &v.y(), &v.z(), &rest) != 3 ||
      !v.allFinite()) {
    throw SessionError("--" + key + " " + a.get(key) + ": expected X,Y,Z in " + unit);
  }
  return v;
}

#ifdef PTZ_CALIB_HAVE_HARDWARE
// Without --slave-base / --master-height the configuration's calibration.slave_base_survey_m /
// master_height_above_ground_m are used (HardwareRig).
HardwareNominalOptions hardware_options(const Args& a) {
  HardwareNominalOptions h;
  h.master_focal_guess_px = a.number("master-focal-guess", 0.0);
  h.master_intrinsics = a.get("master-intrinsics");
  h.slave_intrinsics = a.get("slave-intrinsics");
  if (a.has("slave-base")) h.slave_base_m = triple(a, "slave-base", "m");
  if (a.has("master-height")) h.master_height_above_ground_m = a.number("master-height", 0.0);
  return h;
}
#endif

#ifdef PTZ_CALIB_HAVE_SIM
ptz::sim::Scenario load_scenario_or_fail(const std::string& path) {
  try {
    return ptz::sim::load_scenario(path);
  } catch (const std::exception& e) {
    throw SessionError(std::string("scenario: ") + e.what());
  }
}
#endif

void print_pairs(const PairsResult& r, const std::string& out) {
  std::printf(
      "pairs: %zu correspondences of %d features (%d rejected), %d linked observations in other "
      "nodes\n",
      r.pairs.size() - static_cast<size_t>(r.linked), r.features_tried, r.features_rejected,
      r.linked);
  std::printf(
      "seconds per correspondence %.3f (clock time incl. slews; %.1f s total), compute %.1f s\n",
      r.seconds_per_correspondence, r.total_seconds, r.compute_seconds);
  std::printf("iterations mean %.2f, first-pointing offset median %.1f px\n",
              r.report["iterations_mean"].get<double>(),
              r.report["first_offset_px_median"].get<double>());
  if (!r.landmarks.empty())
    std::printf("landmarks sighted by both gimbals: %zu\n", r.landmarks.size());
  std::printf("wrote %s/pairs.json, report.json, master_pixels.png, offsets.png\n", out.c_str());
}

// Runs `run` on the rig the arguments name: --sim SCENARIO.toml (the simulator in process, on its
// virtual clock) or --config RIG.toml (the daemon's configuration: real protocols). `session`
// names the subcommand in messages.
int on_rig(const Args& a, const std::string& session,
           const std::function<int(RigDevices&, const RigNominal&)>& run) {
  if (a.has("sim")) {
#ifdef PTZ_CALIB_HAVE_SIM
    const ptz::sim::Scenario scenario = load_scenario_or_fail(a.get("sim"));
    SimRigDevices sim(scenario);
    RigDevices d = sim.devices();
    SimNominalOptions no;
    no.master_focal_guess_px = a.number("master-focal-guess", no.master_focal_guess_px);
    return run(d, sim_nominal(scenario, no));
#else
    throw SessionError(session + " --sim: this build has no simulator");
#endif
  }
  if (a.has("config")) {
#ifdef PTZ_CALIB_HAVE_HARDWARE
    HardwareRig hw(
        a.get("config"), hardware_options(a),
        static_cast<int>(a.number("rt-priority", HardwareRig::kDefaultRealtimePriority)));
    RigDevices d = hw.devices();
    return run(d, hw.nominal());
#else
    throw SessionError(session + " --config: this build has no hardware back-end (daemon)");
#endif
  }
  throw SessionError(session + ": --sim SCENARIO.toml or --config RIG.toml is required");
}

int cmd_pairs(const Args& a) {
  PairsOptions o = pairs_options(a);
  for (const std::string& text : a.all("landmark")) {
    o.landmarks.push_back(parse_landmark_target(text));
    if (!o.landmarks.back().pixel && !a.has("manual")) {
      throw SessionError("--landmark " + text +
                         ": no master pixel: give @U_PX,V_PX or pick it with --manual");
    }
  }
  return on_rig(a, "pairs", [&](RigDevices& d, const RigNominal& n) {
    // --manual: the operator reviews each node's features on the terminal (docs/calibration.md).
    std::unique_ptr<StreamFeatureReviewer> operator_review;
    if (a.has("manual")) {
      operator_review =
          std::make_unique<StreamFeatureReviewer>(std::cin, std::cerr, o.out_dir + "/review");
    }
    print_pairs(run_pairs_session(d, n, o, operator_review.get()), o.out_dir);
    return 0;
  });
}

// --KEY X,Y,Z in millimetres, returned in metres.
Eigen::Vector3d vector_mm(const Args& a, const std::string& key) {
  return triple(a, key, "mm") / 1e3;
}

int cmd_fit(const Args& a) {
  FitSessionOptions o;
  o.pairs_file = a.get("pairs");
  o.out_dir = a.get("out");
  o.calibration_file = a.get("calibration");
  o.master_intrinsics = a.get("master-intrinsics");
  o.budget_mrad = a.number("budget-mrad", 0.0);
  o.folds = static_cast<int>(a.number("folds", 3));
  o.scene = a.get("scene", "auto");
  for (const std::string& l : a.all("landmark")) o.landmarks.push_back(parse_landmark(l));
  o.camera_offset_sigma_m = a.number("camera-offset-sigma-mm", 1e3 * o.camera_offset_sigma_m) / 1e3;
  o.camera_yaw_sigma_rad = a.number("camera-yaw-sigma-mrad", 1e3 * o.camera_yaw_sigma_rad) / 1e3;
  if (a.has("master-camera-offset-mm")) {
    o.master_camera_offset_m = vector_mm(a, "master-camera-offset-mm");
  }
  if (a.has("slave-camera-offset-mm")) {
    o.slave_camera_offset_m = vector_mm(a, "slave-camera-offset-mm");
  }
  FitSessionResult r = run_fit_session(o);
  const auto& sel = r.report["selection"];
  std::printf("fit: %d correspondences; scene %s; recommended %s (within budget %s): %s\n",
              sel["correspondences"].get<int>(), r.scene_has_depth ? "with depth" : "one plane",
              sel["recommended"].get<std::string>().c_str(),
              sel["recommended_within_budget"].get<bool>() ? "yes" : "no",
              sel["reason"].get<std::string>().c_str());
  for (const auto& c : sel["candidates"]) {
    std::printf("  %-13s held-out rms %.3f mrad (%d, %d failed)%s%s\n",
                c["model"].get<std::string>().c_str(), c["held_out"]["rms_mrad"].get<double>(),
                c["held_out"]["count"].get<int>(), c["held_out"]["failed"].get<int>(),
                c.contains("error") ? "  error: " : "",
                c.contains("error") ? c["error"].get<std::string>().c_str() : "");
  }
  if (r.report.contains("rig_model_sigma") && !r.report["rig_model_sigma"].contains("error")) {
    const auto& s = r.report["rig_model_sigma"];
    const auto& m = s["master"];
    const auto& v = s["slave"];
    const auto& b = v["base_position_mm"];
    std::printf(
        "  1-sigma: master fx %.2f, cx %.2f, cy %.2f px; master tilt zero %.3f, heading %.3f "
        "mrad; slave tilt zero %.3f mrad, base %.1f %.1f %.1f mm (report.json rig_model_sigma)\n",
        s["master_camera"]["fx"].get<double>(), s["master_camera"]["cx"].get<double>(),
        s["master_camera"]["cy"].get<double>(), m["tilt_zero_mrad"].get<double>(),
        s["world_rotation_mrad"][2].get<double>(), v["tilt_zero_mrad"].get<double>(),
        b[0].get<double>(), b[1].get<double>(), b[2].get<double>());
    std::string prior_set;
    for (const auto& name : s["set_by_prior"]) prior_set += " " + name.get<std::string>() + ",";
    if (!prior_set.empty()) {
      prior_set.pop_back();
      std::printf("  set by their priors, not by the data:%s\n", prior_set.c_str());
    }
  }
  if (a.has("truth-scenario")) {
#ifdef PTZ_CALIB_HAVE_SIM
    if (!r.calibration.rig_model)
      throw SessionError("fit --truth-scenario: no RigModel was fitted");
    const ptz::sim::Scenario s = load_scenario_or_fail(a.get("truth-scenario"));
    const nlohmann::json t = compare_with_scenario(*r.calibration.rig_model, s);
    r.report["truth_comparison"] = t;
    write_json_atomic(o.out_dir + "/report.json", r.report);
    std::printf("truth (%s): %s\n", a.get("truth-scenario").c_str(), t.dump(1).c_str());
#else
    throw SessionError("fit --truth-scenario: this build has no simulator");
#endif
  }
  std::printf(
      "wrote %s, %s/report.json, residuals.png, error_vs_pan_tilt.png, error_vs_range.png\n",
      r.report["calibration_file"].get<std::string>().c_str(), o.out_dir.c_str());
  return 0;
}

int cmd_check(const Args& a) {
  CheckOptions o;
  o.calibration_file = a.get("calibration");
  o.out_dir = a.get("out");
  o.pairs = pairs_options(a);
  o.pairs.out_dir = o.out_dir;
  o.nodes = static_cast<int>(a.number("nodes", o.nodes));
  o.drift_threshold_mrad = a.number("threshold-mrad", o.drift_threshold_mrad);
  auto report = [&](const CheckResult& r) {
    std::printf("check: %d correspondences re-measured; drift rms %.3f mrad, max %.3f mrad; %s\n",
                r.count, r.rms_mrad, r.max_mrad,
                r.drifted ? "DRIFTED: recalibrate" : "within threshold");
    std::printf("wrote %s/report.json, drift.png\n", o.out_dir.c_str());
    return r.drifted ? 3 : 0;
  };
  return on_rig(a, "check", [&](RigDevices& d, const RigNominal& n) {
    return report(run_check_session(d, n, o));
  });
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    usage();
    return 2;
  }
  const std::string cmd = argv[1];
  // Ceres logs a warning each time Levenberg-Marquardt rejects a step whose damped normal
  // equations are not positive definite (a far point's depth, the gauge before damping grows);
  // it then retries with a smaller trust region. Such steps are routine, not a fit failure: the
  // fit's report states convergence and residuals. Errors still print.
  FLAGS_minloglevel = google::GLOG_ERROR;
  try {
    const Args a = parse(argc, argv, 2);
    refuse_unknown_options(cmd, a);
    if (cmd == "intrinsics") return cmd_intrinsics(a);
    if (cmd == "zoom") return cmd_zoom(a);
    if (cmd == "pairs") return cmd_pairs(a);
    if (cmd == "fit") return cmd_fit(a);
    if (cmd == "check") return cmd_check(a);
    usage();
    std::cerr << "ptztrack-calib: unknown session " << cmd << "\n";
    return 2;
  } catch (const SessionError& e) {
    std::cerr << "ptztrack-calib " << cmd << ": " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "ptztrack-calib " << cmd << ": " << e.what() << "\n";
    return 1;
  }
}
