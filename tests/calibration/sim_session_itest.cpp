// Full calibration sessions against the simulator in process (default scenario, virtual clock):
// `pairs` then `fit` (with four surveyed landmarks) recovers the scenario's true rig as far as far
// features allow, and its pointing in ENU; `check` sees a drifted encoder; a rig that
// does not answer ends the session with a message naming the device.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "calibration/app_sim_devices.hpp"
#include "calibration/check_session.hpp"
#include "calibration/fit_session.hpp"
#include "calibration/pairs_session.hpp"
#include "calibration/session_common.hpp"
#include "core/angles.hpp"
#include "tests/calibration/landmark_sightings.hpp"
#include "tests/calibration/sigma_checks.hpp"
#include "tests/calibration/temp_dir.hpp"

namespace ptz::calibration {
namespace {

namespace fs = std::filesystem;

std::string temp_dir(const std::string& name) { return fresh_temp_dir("ptz_sim_calib_", name); }

sim::Scenario default_scenario() {
  return sim::load_scenario(std::string(PTZ_SIM_SCENARIO_DIR) + "/default.toml");
}

core::LutGrid session_grid() {
  core::LutGrid g;
  g.pan_min_rad = core::deg_to_rad(-40);
  g.pan_step_rad = core::deg_to_rad(20);
  g.pan_count = 5;
  g.tilt_min_rad = core::deg_to_rad(-12);  // the default scene's texture is a band around the
  g.tilt_step_rad = core::deg_to_rad(6);   // horizon: tilting moves it over the master image
  g.tilt_count = 5;
  return g;
}

// An axis that stops answering after `good_reads` reads (a drive off the bus).
class DeadAxis final : public drivers::Axis {
 public:
  DeadAxis(drivers::Axis* inner, int good_reads) : inner_(inner), left_(good_reads) {}
  const std::string& name() const override { return inner_->name(); }
  void configure() override {}
  void activate() override {}
  void deactivate() override {}
  drivers::CycleResult read(drivers::AxisState* s) override {
    if (left_-- > 0) return inner_->read(s);
    return drivers::CycleResult::fail(name() + ": SDO timeout after 50 ms");
  }
  drivers::CycleResult write_position(double p) override { return inner_->write_position(p); }
  drivers::CycleResult set_mode(drivers::AxisMode m) override { return inner_->set_mode(m); }
  drivers::CycleResult home() override { return inner_->home(); }
  drivers::CycleResult quick_stop() override { return inner_->quick_stop(); }
  drivers::CycleResult fault_reset() override { return inner_->fault_reset(); }
  const drivers::AxisLimits& limits() const override { return inner_->limits(); }

 private:
  drivers::Axis* inner_;
  int left_;
};

TEST(SimCalibration, PairsThenFitRecoverTheTrueRig) {
  const sim::Scenario scenario = default_scenario();
  SimRigDevices sim(scenario);
  RigDevices devices = sim.devices();
  SimNominalOptions no;
  no.survey_error_m = {0.004, -0.006, 0.003};  // tape survey of the slave position, a few mm off
  const RigNominal nominal = sim_nominal(scenario, no);
  PairsOptions po;
  po.grid = session_grid();
  po.out_dir = temp_dir("pairs");
  const PairsResult pr = run_pairs_session(devices, nominal, po);
  // pr.pairs holds the measured correspondences, then the linked observations.
  const size_t measured = pr.pairs.size() - static_cast<size_t>(pr.linked);
  std::printf(
      "pairs: %zu correspondences (%d features, %d rejected) and %d linked observations, %.3f s "
      "per correspondence (virtual clock, slews included), compute %.1f s, iterations mean %.2f\n",
      measured, pr.features_tried, pr.features_rejected, pr.linked, pr.seconds_per_correspondence,
      pr.compute_seconds, pr.report["iterations_mean"].get<double>());
  for (const auto& w : pr.warnings) std::printf("  warning: %s\n", w.c_str());
  EXPECT_GE(measured, 100u);
  EXPECT_LE(pr.seconds_per_correspondence, 2.0);

  FitSessionOptions fo;
  fo.pairs_file = po.out_dir + "/pairs.json";
  fo.out_dir = temp_dir("fit");
  // Four surveyed landmarks sighted by both gimbals, as in the protocol test: the fit's frame is
  // ENU and the slave's rays absolute (docs/calibration.md, "Heading").
  fo.landmarks = test_landmarks::surveyed(scenario, test_landmarks::kDefaultScenarioLandmarks);
  ASSERT_EQ(fo.landmarks.size(), 4u);
  const FitSessionResult fr = run_fit_session(fo);
  ASSERT_TRUE(fr.calibration.rig_model) << fr.report.dump(1);
  EXPECT_TRUE(fr.scene_has_depth);
  const nlohmann::json t = compare_with_scenario(*fr.calibration.rig_model, scenario);
  std::printf("selection: %s\n", fr.report["selection"]["reason"].get<std::string>().c_str());
  std::printf("truth: %s\n", t.dump(1).c_str());
  // The calibration goals. Met on the default scenario: the master focal length (the slave as a
  // goniometer plus the same features found again in other master images).
  EXPECT_LT(std::abs(t["master_focal_px"]["error_fraction_fx"].get<double>()), 0.002);
  EXPECT_LT(std::abs(t["master_focal_px"]["error_fraction_fy"].get<double>()), 0.002);
  // Printed, not asserted (docs/calibration.md, "Encoder zeros: what they trade with"): the
  // master's encoder zeros share their effect with its principal point and its base's level, the
  // offsets with far features' free depths; the pointing they give together is within 0.1 mrad.
  // Beside each error: the fit's own 1-sigma (report.json rig_model_sigma, "What the data
  // determine"); asserted: every error within 3 sigma, so the report does not claim more certainty
  // than the session has.
  const nlohmann::json& w = t["world_frame"];
  const nlohmann::json& sigma = fr.report["rig_model_sigma"];
  ASSERT_FALSE(sigma.contains("error")) << sigma.dump();
  const double fx_true = t["master_focal_px"]["true"].get<double>();
  const auto& pp = t["master_principal_point_px"];
  expect_errors_within_3_sigma({
      {"master fx error (fraction)", t["master_focal_px"]["error_fraction_fx"].get<double>(),
       sigma["master_camera"]["fx"].get<double>() / fx_true, 0.002},
      {"master pan zero error, ENU (mrad)", w["master_pan_zero_error_mrad"].get<double>(),
       sigma["world_rotation_mrad"][2].get<double>(), 0.1},
      {"master tilt zero error (mrad)",
       t["encoder_zeros_mrad"]["master_tilt_zero_error"].get<double>(),
       sigma["master"]["tilt_zero_mrad"].get<double>(), 0.1},
      {"slave pan zero error, ENU (mrad)", w["slave_pan_zero_error_mrad"].get<double>(),
       sigma["slave_heading_mrad"].get<double>(), 0.1},
      {"slave tilt zero error (mrad)",
       t["encoder_zeros_mrad"]["slave_tilt_zero_error"].get<double>(),
       sigma["slave"]["tilt_zero_mrad"].get<double>(), 0.1},
      {"slave base position error (mm)", w["slave_base_position_error_norm_mm"].get<double>(),
       json_norm(sigma["slave"]["base_position_mm"]), 5.0},
      {"slave camera centre error, max (mm)", w["slave_camera_centre_error_max_mm"].get<double>(),
       std::nullopt, 5.0},
      {"master camera offset error (mm)",
       t["camera_offsets_mm"]["master_error_norm_mm"].get<double>(),
       json_norm(sigma["master"]["camera_offset_mm"]), 5.0},
      {"slave camera offset error (mm)",
       t["camera_offsets_mm"]["slave_error_norm_mm"].get<double>(),
       json_norm(sigma["slave"]["camera_offset_mm"]), 5.0},
      {"master cy error (px; 0.1 px = 0.09 mrad)",
       pp["fitted"][1].get<double>() - pp["true"][1].get<double>(),
       sigma["master_camera"]["cy"].get<double>(), 0.1},
      {"master image-centre ray az error (mrad)",
       w["master_centre_ray_az_el_error_mrad"][0].get<double>(), std::nullopt, 0.1},
      {"master image-centre ray el error (mrad)",
       w["master_centre_ray_az_el_error_mrad"][1].get<double>(), std::nullopt, 0.1},
      {"slave boresight rms error (mrad)", w["slave_boresight_error_mrad"]["rms"].get<double>(),
       std::nullopt, 0.1},
  });
  // The slave's pan zero in ENU trades with its camera yaw (they turn the boresight alike): the
  // camera-yaw prior sets the split, and the report says so.
  std::printf("set by their priors: %s\n", sigma["set_by_prior"].dump().c_str());
  EXPECT_NE(
      std::find(sigma["set_by_prior"].begin(), sigma["set_by_prior"].end(), "slave camera yaw"),
      sigma["set_by_prior"].end());
  // What the landmarks do give: the pointing in ENU (the in-process session is deterministic).
  for (int i = 0; i < 2; ++i) {
    EXPECT_LT(std::abs(w["master_centre_ray_az_el_error_mrad"][i].get<double>()), 0.1) << i;
  }
  EXPECT_LT(w["slave_boresight_error_mrad"]["rms"].get<double>(), 0.1);

  // check: the stored calibration on the same rig shows no drift; after the slave pan encoder
  // slips by 10 mrad it does.
  CheckOptions co;
  co.calibration_file = fo.out_dir + "/calibration.json";
  co.out_dir = temp_dir("check");
  co.pairs = po;
  const CheckResult ok = run_check_session(devices, nominal, co);
  std::printf("check (no drift): rms %.3f mrad over %d\n", ok.rms_mrad, ok.count);
  EXPECT_FALSE(ok.drifted);
  sim::DriveDynamics* pan = sim.rig().drive("slave_pan");
  {
    std::lock_guard lock(sim.rig().mutex());
    pan->set_encoder_position(pan->measured_position_rad() + 10e-3);
  }
  co.out_dir = temp_dir("check_drift");
  const CheckResult drift = run_check_session(devices, nominal, co);
  std::printf("check (10 mrad slip): rms %.3f mrad over %d\n", drift.rms_mrad, drift.count);
  EXPECT_TRUE(drift.drifted);
  EXPECT_GT(drift.rms_mrad, 7.0);
}

TEST(SimCalibration, ACameraThatDoesNotAnswerEndsTheSessionNamingIt) {
  const sim::Scenario scenario = default_scenario();
  SimRigDevices sim(scenario);
  RigDevices devices = sim.devices();
  sim.slave_camera().set_dead(true);
  PairsOptions po;
  po.grid = session_grid();
  po.out_dir = temp_dir("dead_camera");
  try {
    run_pairs_session(devices, sim_nominal(scenario), po);
    FAIL() << "expected SessionError";
  } catch (const SessionError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("slave"), std::string::npos) << m;
    EXPECT_NE(m.find("no frame"), std::string::npos) << m;
  }
  EXPECT_FALSE(fs::exists(po.out_dir + "/pairs.json"));
}

TEST(SimCalibration, AnAxisThatStopsAnsweringEndsTheSessionNamingIt) {
  const sim::Scenario scenario = default_scenario();
  SimRigDevices sim(scenario);
  RigDevices devices = sim.devices();
  DeadAxis dead(devices.master_tilt, 3);
  devices.master_tilt = &dead;
  PairsOptions po;
  po.grid = session_grid();
  po.out_dir = temp_dir("dead_axis");
  try {
    run_pairs_session(devices, sim_nominal(scenario), po);
    FAIL() << "expected SessionError";
  } catch (const SessionError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("master_tilt"), std::string::npos) << m;
    EXPECT_NE(m.find("does not answer"), std::string::npos) << m;
  }
}

// Manual mode through the session: the "operator" (a script of review lines) drops the first
// candidate of the first node and adds a pixel of its own, then ends the grid at the second node.
class ScriptedReviewer final : public FeatureReviewer {
 public:
  explicit ScriptedReviewer(std::vector<std::string> lines) : lines_(std::move(lines)) {}
  FeatureReview review(const FeatureReviewRequest& r) override {
    requests.push_back(r);
    std::string line = lines_.at(requests.size() - 1);
    if (line == "drop 1 add near 1") {
      // The operator's pick: 3 px right of candidate 1, on the same textured corner.
      char b[64];
      std::snprintf(b, sizeof b, "drop 1 add %.0f,%.0f", r.candidates.at(0).x() + 3,
                    r.candidates.at(0).y());
      line = b;
    }
    FeatureReview rv;
    std::string error;
    if (!apply_review_line(line, r, &rv, &error)) ADD_FAILURE() << line << ": " << error;
    return rv;
  }
  std::vector<FeatureReviewRequest> requests;

 private:
  std::vector<std::string> lines_;
};

TEST(SimCalibration, ManualModeMeasuresTheOperatorsFeaturesAndStopsWhenTold) {
  const sim::Scenario scenario = default_scenario();
  SimRigDevices sim(scenario);
  RigDevices devices = sim.devices();
  PairsOptions po;
  po.grid = session_grid();
  po.grid.tilt_min_rad = core::deg_to_rad(-8);  // eight textured cells in the first image
  po.link_nodes = false;
  po.out_dir = temp_dir("manual");
  ScriptedReviewer operator_script({"drop 1 add near 1", "quit"});
  const PairsResult pr = run_pairs_session(devices, sim_nominal(scenario), po, &operator_script);
  ASSERT_EQ(operator_script.requests.size(), 2u);
  const FeatureReviewRequest& first = operator_script.requests[0];
  ASSERT_GE(first.candidates.size(), 6u);
  const Eigen::Vector2d dropped = first.candidates[0];
  const Eigen::Vector2d added = dropped + Eigen::Vector2d(3, 0);
  int at_added = 0;
  for (const auto& p : pr.pairs) {
    EXPECT_EQ(p.node, first.node);  // the second node was not measured
    EXPECT_NE(p.c.master_pixel, dropped);
    if (p.c.master_pixel == added) {
      ++at_added;
      EXPECT_TRUE(p.operator_added);
    } else {
      EXPECT_FALSE(p.operator_added);
    }
  }
  EXPECT_EQ(at_added, 1);
  EXPECT_EQ(pr.features_tried, static_cast<int>(first.candidates.size()));
  EXPECT_EQ(pr.pairs.size(), static_cast<size_t>(pr.features_tried - pr.features_rejected));
  const nlohmann::json& m = pr.report.at("manual");
  EXPECT_EQ(m.at("nodes_reviewed"), 2);
  EXPECT_EQ(m.at("pixels_added"), 1);
  EXPECT_EQ(m.at("nodes_skipped"), 0);
  EXPECT_EQ(m.at("ended"), "the operator ended the grid at node " +
                               std::to_string(operator_script.requests[1].node));
  // The operator's pick survives the pairs file.
  const PairsFile file = read_pairs_file(po.out_dir + "/pairs.json");
  int added_in_file = 0;
  for (const auto& p : file.pairs) added_in_file += p.operator_added ? 1 : 0;
  EXPECT_EQ(added_in_file, 1);
}

int run(const std::string& args, std::string* output) {
  const std::string out = temp_dir("cli") + "/out.txt";
  const std::string cmd =
      std::string(PTZ_BINARY_DIR) + "/bin/ptztrack-calib " + args + " > " + out + " 2>&1";
  const int status = std::system(cmd.c_str());
  std::ifstream in(out);
  std::stringstream s;
  s << in.rdbuf();
  *output = s.str();
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

TEST(CalibCli, BadInputExitsNonZeroWithAMessage) {
  std::string out;
  EXPECT_EQ(run("fit --pairs /nonexistent/pairs.json --out " + temp_dir("cli_fit"), &out), 2);
  EXPECT_NE(out.find("/nonexistent/pairs.json: cannot open"), std::string::npos) << out;
  EXPECT_EQ(run("fit --pairs p.json --out " + temp_dir("cli_fit") + " --slave-camera-offset-mm 1,2",
                &out),
            2);
  EXPECT_NE(out.find("--slave-camera-offset-mm 1,2: expected X,Y,Z in mm"), std::string::npos)
      << out;
  EXPECT_EQ(
      run("fit --pairs p.json --out " + temp_dir("cli_fit") + " --camera-offset-sigma-mm 0", &out),
      2);
  EXPECT_NE(out.find("--camera-offset-sigma-mm must be > 0"), std::string::npos) << out;
  EXPECT_EQ(
      run("fit --pairs p.json --out " + temp_dir("cli_fit") + " --camera-yaw-sigma-mrad -1", &out),
      2);
  EXPECT_NE(out.find("--camera-yaw-sigma-mrad must be > 0"), std::string::npos) << out;
  // A mistyped option is refused before anything runs, not ignored.
  EXPECT_EQ(
      run("fit --pairs p.json --out " + temp_dir("cli_fit") + " --camera-yaw-sigma-mrd 1", &out),
      2);
  EXPECT_NE(out.find("unknown option --camera-yaw-sigma-mrd (docs/calibration.md lists fit's "
                     "options)"),
            std::string::npos)
      << out;
  EXPECT_EQ(run("pairs --sim x.toml --out " + temp_dir("cli_p") + " --folds 3", &out), 2);
  EXPECT_NE(out.find("unknown option --folds"), std::string::npos) << out;
  EXPECT_EQ(run("intrinsics --images /nonexistent --out " + temp_dir("cli_i"), &out), 2);
  EXPECT_NE(out.find("--images /nonexistent: not a folder"), std::string::npos) << out;
  EXPECT_EQ(run("zoom --step 0=/x --out " + temp_dir("cli_z"), &out), 2);
  EXPECT_NE(out.find("at least 2 zoom steps"), std::string::npos) << out;
  EXPECT_EQ(run("pairs --sim /nonexistent.toml --out " + temp_dir("cli_p"), &out), 2);
  EXPECT_NE(out.find("/nonexistent.toml"), std::string::npos) << out;
  EXPECT_EQ(run("pairs --sim x.toml --landmark 1,2,3@4 --out " + temp_dir("cli_p"), &out), 2);
  EXPECT_NE(out.find("--landmark 1,2,3@4: PAN_DEG,TILT_DEG needs 2 comma-separated numbers, got 1"),
            std::string::npos)
      << out;
  EXPECT_EQ(run("pairs --sim x.toml --landmark 1,2,3@4,5 --out " + temp_dir("cli_p"), &out), 2);
  EXPECT_NE(out.find("--landmark 1,2,3@4,5: no master pixel: give @U_PX,V_PX or pick it with "
                     "--manual"),
            std::string::npos)
      << out;
#ifdef PTZ_CALIB_HAVE_HARDWARE
  EXPECT_EQ(
      run("check --config x.toml --slave-base 3,0 --calibration c.json --out " + temp_dir("cli_c"),
          &out),
      2);
  EXPECT_NE(out.find("--slave-base 3,0: expected X,Y,Z in m"), std::string::npos) << out;
#endif
  EXPECT_EQ(run("frobnicate", &out), 2);
}

// `pairs --manual` on the terminal: a refused line is named and asked again; the operator's
// drop is applied; end of input after the first node ends the grid with the pairs kept.
TEST(CalibCli, ManualPairsReadTheOperatorsLinesFromStandardInput) {
  const std::string dir = temp_dir("cli_manual");
  {
    std::ofstream in(dir + "/operator.txt");
    in << "drop 1 frob\ndrop 1\n";
  }
  std::string out;
  const int status = run("pairs --sim " + std::string(PTZ_SIM_SCENARIO_DIR) +
                             "/default.toml --max-nodes 3 --manual --out " + dir + "/out < " + dir +
                             "/operator.txt",
                         &out);
  EXPECT_EQ(status, 0) << out;
  EXPECT_NE(out.find("node 0: 'drop frob': no candidate frob (1..8); nothing applied, try again"),
            std::string::npos)
      << out;
  EXPECT_NE(out.find("candidates in " + dir + "/out/review/node_00.png"), std::string::npos) << out;
  EXPECT_TRUE(fs::exists(dir + "/out/review/node_00.png"));
  const nlohmann::json report = read_json_file(dir + "/out/report.json");
  EXPECT_EQ(report.at("manual").at("nodes_reviewed"), 2) << report.dump(1);
  EXPECT_EQ(report.at("manual").at("candidates_dropped"), 1) << report.dump(1);
  EXPECT_EQ(report.at("manual").at("ended"), "operator input ended at node 1") << report.dump(1);
}

}  // namespace
}  // namespace ptz::calibration
