// A calibration session through the real protocols, then the daemon on its result.
//
// ptztrack-sim serves the default scenario's rig (GigE Vision fake cameras on 127.0.0.2/.3, CANopen
// CiA 402 master drives over the UDP frame hub, Modbus TCP slave drives) in a private network
// namespace; `ptztrack-calib pairs --config` drives it with the daemon's own configuration
// (config/sim.toml, calibration paths pointed into the test's folder), then `fit` makes the
// calibration file and is compared with the scenario's truth. Second phase: ptztrackd tracks the
// default scenario's car once on the fitted calibration and once on the simulator's truth
// (`ptztrack-sim-calibration`), each run scored against the truth file the same way
// (daemon::TruthIndex, as `ptztrack-ctl watch --truth` does). docs/calibration.md.
#include <gtest/gtest.h>

#ifdef PTZ_CALIB_HAVE_HARDWARE  // the daemon's hardware back-end (and its truth scoring) is built

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "daemon/truth_compare.hpp"
#include "sim/scenario.hpp"
#include "tests/calibration/landmark_sightings.hpp"
#include "tests/calibration/sigma_checks.hpp"
#include "tests/daemon/e2e_support.hpp"

namespace {

using namespace ptz::daemon::testing;

// The session's master grid (encoder angles, deg; START:STEP:COUNT) for the protocol run: pan
// -40 to 120 in 40 deg steps, tilt -8 and -2 (pairs about 60 s of real time). Neighbouring pan
// nodes share a third of the image; five of them link enough rotation-only observations to tie
// the master focal length down: with three (-40 to 40) its error scattered from +0.01 to -0.16 %
// over five sessions, over the 0.2 % asserted below once in CI; with five, +0.01 / +0.04 %
// (docs/calibration.md).
const std::string kGrid = "-40:40:5,-8:6:2";
const std::string kCalibrationScenario = kSource + "/sim/scenarios/default.toml";
// What the session knows of the rig before it starts (datasheet and survey; docs/calibration.md):
// the slave gimbal 3 m east of the master (tape survey), the master 8 m above the ground, a
// datasheet focal length 0.7 % off the truth (1108 px).
const std::string kSlaveBase = "3.004,-0.006,0.003";
const std::string kMasterHeight = "8";
const std::string kMasterFocalGuess = "1100";
// Daemon phase: the car enters the master image ~12.7 s into the scenario (it stops at 40 s).
constexpr int kSimSeconds = 90;  // outlives the daemon (start-up of the simulator included)
constexpr int kDaemonSeconds = 38;

// config/sim.toml with the calibration files replaced.
fs::path write_daemon_config(const fs::path& dir, const std::string& name,
                             const fs::path& calibration, const fs::path& slave_intrinsics) {
  std::string text = read_file(fs::path(kSource) / "config" / "sim.toml");
  replace(&text, "file = \"../build/sim/calibration.json\"",
          "file = \"" + calibration.string() + "\"");
  replace(&text, "slave_intrinsics = \"../build/sim/slave_intrinsics.yaml\"",
          "slave_intrinsics = \"" + slave_intrinsics.string() + "\"");
  const fs::path config = dir / (name + ".toml");
  std::ofstream(config) << text;
  return config;
}

int run(const std::string& cmd) {
  std::printf("$ %s\n", cmd.c_str());
  std::fflush(stdout);
  const int rc = std::system(cmd.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

struct TrackRun {
  ptz::daemon::TruthScore score;
  json summary;
};

// One daemon run against a fresh simulator (the scenario's clock starts with the simulator).
TrackRun track(const fs::path& dir, const std::string& name, const fs::path& config) {
  std::fflush(stdout);  // the children's freopen would write out a copy of unflushed output
  TrackRun out;
  const fs::path truth = dir / (name + "_truth.jsonl"), tracks = dir / (name + "_tracks.jsonl");
  Child sim({kBin + "ptztrack-sim", "--scenario", kSource + "/sim/scenarios/default.toml",
             "--duration", std::to_string(kSimSeconds), "--truth", truth.string()},
            dir, name + "_sim");
  EXPECT_TRUE(sim.wait_stderr("drive slave_tilt:", 90.0)) << read_file(sim.err);
  Child daemon({kBin + "ptztrackd", "--config", config.string(), "--duration",
                std::to_string(kDaemonSeconds), "--track-log", tracks.string()},
               dir, name + "_daemon");
  EXPECT_EQ(daemon.wait_exit(kDaemonSeconds + 60.0), 0) << read_file(daemon.err);
  try {
    out.summary = json::parse(read_file(daemon.out));
  } catch (const json::exception& e) {
    ADD_FAILURE() << name << ": daemon summary: " << e.what() << "\n" << read_file(daemon.out);
  }
  ptz::daemon::TruthIndex index(truth.string(), 1280, 800);
  out.score = index.score_run(read_tracks(tracks));
  std::printf(
      "%s: acquire %.2f s, central quarter %.1f %% of %d, pointing p50 %.1f p95 %.1f px, range "
      "within 2 sigma %.1f %% of %d\n",
      name.c_str(), out.score.time_to_acquire_s(), 100 * out.score.central_fraction(),
      out.score.slave_frames_after_acquisition, out.score.pointing_error_p50_px,
      out.score.pointing_error_p95_px, 100 * out.score.range_fraction(), out.score.range_samples);
  return out;
}

TEST(CalibrationRig, PairsFitAndTrackThroughTheRealProtocols) {
  PTZ_RUN_IN_NETNS("CalibrationRig.PairsFitAndTrackThroughTheRealProtocols");
  const fs::path dir =
      fs::temp_directory_path() / ("ptztrack-calib-e2e-" + std::to_string(getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir / "truth");
  // The slave's intrinsics at its working zoom stand in for a `zoom` session (the simulator's lens
  // table); the truth calibration is the comparison run's. The session's configuration names the
  // calibration file the fit will write, which does not exist yet: a first calibration
  // (daemon::ConfigUse::kCalibrationSession).
  ASSERT_EQ(run(kBin + "ptztrack-sim-calibration --scenario " + kSource +
                "/sim/scenarios/default.toml --out " + (dir / "truth").string() + " >/dev/null"),
            0);
  const fs::path slave_intrinsics = dir / "truth" / "slave_intrinsics.yaml";
  const fs::path fitted = dir / "fit" / "calibration.json";
  ASSERT_FALSE(fs::exists(fitted));
  const fs::path session_config = write_daemon_config(dir, "session", fitted, slave_intrinsics);

  // ---- phase 1: pairs through the protocols, then fit
  {
    std::fflush(stdout);
    Child sim({kBin + "ptztrack-sim", "--scenario", kCalibrationScenario, "--duration", "600"}, dir,
              "calib_sim");
    ASSERT_TRUE(sim.wait_stderr("drive slave_tilt:", 90.0)) << read_file(sim.err);
    const int rc =
        run(kBin + "ptztrack-calib pairs --config " + session_config.string() + " --slave-base " +
            kSlaveBase + " --master-height " + kMasterHeight + " --master-focal-guess " +
            kMasterFocalGuess + " --grid " + kGrid + " --out " + (dir / "pairs").string());
    ASSERT_EQ(rc, 0) << "pairs --config failed; simulator stderr:\n" << read_file(sim.err);
  }
  const json pairs_report = json::parse(read_file(dir / "pairs" / "report.json"));
  std::printf("pairs report: %s\n", pairs_report.dump().c_str());
  EXPECT_GE(pairs_report["correspondences"].get<int>(), 12);
  // Four surveyed landmarks sighted by both gimbals (computed through the simulator's true rig
  // with survey and sighting errors: tests/calibration/landmark_sightings.hpp) give the fit its
  // frame and the slave its absolute rays (docs/calibration.md, "Heading").
  std::string landmarks;
  {
    const ptz::sim::Scenario scenario = ptz::sim::load_scenario(kCalibrationScenario);
    for (const auto& l : ptz::calibration::test_landmarks::surveyed(
             scenario, ptz::calibration::test_landmarks::kDefaultScenarioLandmarks)) {
      landmarks += " --landmark " + ptz::calibration::test_landmarks::landmark_arg(l);
    }
  }
  ASSERT_EQ(run(kBin + "ptztrack-calib fit --pairs " + (dir / "pairs" / "pairs.json").string() +
                " --out " + (dir / "fit").string() + " --calibration " + fitted.string() +
                " --truth-scenario " + kCalibrationScenario + landmarks),
            0);
  const json fit = json::parse(read_file(dir / "fit" / "report.json"));
  const json& sel = fit["selection"];
  const double budget = sel["budget_mrad"].get<double>();
  double selected_held_out = -1, rig_held_out = -1;
  for (const auto& c : sel["candidates"]) {
    const double h = c["held_out"]["rms_mrad"].get<double>();
    if (c["model"] == sel["recommended"]) selected_held_out = h;
    if (c["model"] == "RigModel") rig_held_out = h;
  }
  const json& truth = fit["truth_comparison"];
  std::printf("fit: recommended %s, held-out rms %.3f mrad (RigModel %.3f), budget %.3f mrad\n",
              sel["recommended"].get<std::string>().c_str(), selected_held_out, rig_held_out,
              budget);
  std::printf("truth comparison: %s\n", truth.dump().c_str());
  EXPECT_TRUE(sel["recommended_within_budget"].get<bool>());
  EXPECT_GE(selected_held_out, 0.0);
  EXPECT_LE(selected_held_out, budget);
  EXPECT_GE(rig_held_out, 0.0);
  EXPECT_LE(rig_held_out, budget);
  // The fit's 1-sigmas (report.json rig_model_sigma) cover its errors against the truth: the
  // report claims no more certainty than the session has (docs/calibration.md, "What the data
  // determine"; on these five-node pairs they are 0.1 % on fx and 1-2 mrad on the master zeros).
  {
    const json& sigma = fit["rig_model_sigma"];
    ASSERT_FALSE(sigma.contains("error")) << sigma.dump();
    ptz::calibration::expect_errors_within_3_sigma({
        {"master fx (px)",
         truth["master_focal_px"]["fitted_fx"].get<double>() -
             truth["master_focal_px"]["true"].get<double>(),
         sigma["master_camera"]["fx"].get<double>()},
        {"master tilt zero (mrad)",
         truth["encoder_zeros_mrad"]["master_tilt_zero_error"].get<double>(),
         sigma["master"]["tilt_zero_mrad"].get<double>()},
        {"master heading (mrad)", truth["world_frame"]["master_pan_zero_error_mrad"].get<double>(),
         sigma["world_rotation_mrad"][2].get<double>()},
        {"slave tilt zero (mrad)",
         truth["encoder_zeros_mrad"]["slave_tilt_zero_error"].get<double>(),
         sigma["slave"]["tilt_zero_mrad"].get<double>()},
    });
  }
  // Master focal length: the goal's 0.2 % (+0.05 to +0.14 % in loaded runs; docs/calibration.md).
  EXPECT_LE(std::abs(truth["master_focal_px"]["error_fraction_fx"].get<double>()), 0.002);
  EXPECT_LE(std::abs(truth["master_focal_px"]["error_fraction_fy"].get<double>()), 0.002);

  // ---- phase 2: the daemon on the fitted calibration, then on the truth
  const fs::path fitted_config = write_daemon_config(dir, "fitted", fitted, slave_intrinsics);
  const fs::path truth_config =
      write_daemon_config(dir, "truth_cal", dir / "truth" / "calibration.json", slave_intrinsics);
  const TrackRun on_fit = track(dir, "fitted", fitted_config);
  const TrackRun on_truth = track(dir, "truth", truth_config);
  std::fflush(stdout);
  std::printf(
      "daemon on fitted vs truth calibration: central quarter %.1f %% vs %.1f %%, range "
      "within 2 sigma %.1f %% vs %.1f %%, acquisition %.2f s vs %.2f s\n",
      100 * on_fit.score.central_fraction(), 100 * on_truth.score.central_fraction(),
      100 * on_fit.score.range_fraction(), 100 * on_truth.score.range_fraction(),
      on_fit.score.time_to_acquire_s(), on_truth.score.time_to_acquire_s());
  // The daemon runs on the fitted file (it holds the RigModel ranging needs) and keeps its
  // set-points inside the limits. With the surveyed landmarks the fitted file is in ENU and its
  // slave side right, so it ranges: without them 0-24 % of the ranges were within 2 sigma (the
  // slave pan zero mrad off). The bounds leave room for a loaded 2-core machine, on which the
  // truth calibration's own figures vary run to run (loaded runs: 88.6-95.5 % of the ranges within
  // 2 sigma; docs/calibration.md, "Daemon on a fitted calibration").
  EXPECT_EQ(on_fit.summary.value("setpoints_outside_limits", -1), 0);
  EXPECT_EQ(on_fit.summary.value("faults", std::string("?")), "");
  EXPECT_GT(on_fit.summary.value("slave_frames", 0), 0);
  EXPECT_GE(on_fit.score.range_fraction(), 0.75);
  EXPECT_GE(on_fit.score.central_fraction(), 0.85);
  if (!::testing::Test::HasFailure()) fs::remove_all(dir);
}

// `check --config` through the same protocols, on a calibration fitted from recorded pairs of the
// default scenario (it holds reference pairs): on the same rig it reports no drift; on a rig whose
// slave pan encoder zero has slipped by 10 mrad (the scenario with that zero changed) it reports
// the drift (exit 3). It never writes the calibration file.
TEST(CalibrationRig, CheckThroughTheRealProtocolsSeesASlippedEncoder) {
  PTZ_RUN_IN_NETNS("CalibrationRig.CheckThroughTheRealProtocolsSeesASlippedEncoder");
  const fs::path dir =
      fs::temp_directory_path() / ("ptztrack-calib-check-" + std::to_string(getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir / "truth");
  ASSERT_EQ(run(kBin + "ptztrack-sim-calibration --scenario " + kCalibrationScenario + " --out " +
                (dir / "truth").string() + " >/dev/null"),
            0);
  const fs::path fitted = dir / "fitted.json";
  ASSERT_EQ(run(kBin + "ptztrack-calib fit --pairs " + kSource +
                "/tests/calibration/data/false_minimum_pairs.json --out " + (dir / "fit").string() +
                " --calibration " + fitted.string() + " >/dev/null"),
            0);
  ASSERT_EQ(json::parse(read_file(fitted))["reference_pairs"].size(), 9u);
  const std::string fitted_text = read_file(fitted);
  // The slipped rig: the slave pan zero 10 mrad (0.5730 deg) further.
  std::string scenario_text = read_file(kCalibrationScenario);
  replace(&scenario_text, "pan_zero_deg = -1.1", "pan_zero_deg = -0.5270");
  const fs::path slipped_scenario = dir / "slipped.toml";
  std::ofstream(slipped_scenario) << scenario_text;
  const fs::path plain_config =
      write_daemon_config(dir, "plain", fitted, dir / "truth" / "slave_intrinsics.yaml");
  // The survey in the configuration instead of --slave-base / --master-height.
  std::string config_text = read_file(plain_config);
  const std::string intrinsics_line =
      "slave_intrinsics = \"" + (dir / "truth" / "slave_intrinsics.yaml").string() + "\"";
  replace(&config_text, intrinsics_line,
          intrinsics_line + "\nslave_base_survey_m = [" + kSlaveBase +
              "]\nmaster_height_above_ground_m = " + kMasterHeight);
  const fs::path config = dir / "session.toml";
  std::ofstream(config) << config_text;
  // Without either, the session stops before it opens a device, naming both.
  ASSERT_EQ(run(kBin + "ptztrack-calib check --config " + plain_config.string() +
                " --master-focal-guess 1100 --calibration " + fitted.string() + " --out " +
                (dir / "no_survey").string() + " > " + (dir / "no_survey.txt").string() + " 2>&1"),
            2);
  EXPECT_NE(read_file(dir / "no_survey.txt")
                .find("--slave-base X,Y,Z or calibration.slave_base_survey_m in " +
                      plain_config.string() + " is required"),
            std::string::npos)
      << read_file(dir / "no_survey.txt");
  auto check = [&](const std::string& scenario, const std::string& out) {
    std::fflush(stdout);
    Child sim({kBin + "ptztrack-sim", "--scenario", scenario, "--duration", "300"}, dir,
              out + "_sim");
    EXPECT_TRUE(sim.wait_stderr("drive slave_tilt:", 90.0)) << read_file(sim.err);
    const int rc = run(kBin + "ptztrack-calib check --config " + config.string() +
                       " --master-focal-guess " + kMasterFocalGuess + " --calibration " +
                       fitted.string() + " --out " + (dir / out).string());
    if (rc != 0 && rc != 3) ADD_FAILURE() << "check exit " << rc << "\n" << read_file(sim.err);
    return rc;
  };
  EXPECT_EQ(check(kCalibrationScenario, "check_same"), 0);
  EXPECT_EQ(check(slipped_scenario.string(), "check_slipped"), 3);
  const json same = json::parse(read_file(dir / "check_same" / "report.json"));
  const json slipped = json::parse(read_file(dir / "check_slipped" / "report.json"));
  std::printf(
      "check on the same rig: rms %.3f mrad (max %.3f) over %d; on the slipped rig: rms "
      "%.3f mrad (max %.3f) over %d; method: %s\n",
      same["drift_rms_mrad"].get<double>(), same["drift_max_mrad"].get<double>(),
      same["count"].get<int>(), slipped["drift_rms_mrad"].get<double>(),
      slipped["drift_max_mrad"].get<double>(), slipped["count"].get<int>(),
      same["method"].get<std::string>().c_str());
  EXPECT_EQ(same["method"].get<std::string>().rfind("reference pairs", 0), 0u);
  EXPECT_FALSE(same["drifted"].get<bool>());
  EXPECT_GE(same["count"].get<int>(), 6);
  EXPECT_LT(same["drift_rms_mrad"].get<double>(), 0.5);
  EXPECT_TRUE(slipped["drifted"].get<bool>());
  EXPECT_GE(slipped["count"].get<int>(), 6);
  EXPECT_NEAR(slipped["drift_rms_mrad"].get<double>(), 10.0, 1.5);
  EXPECT_EQ(read_file(fitted), fitted_text);
  if (!::testing::Test::HasFailure()) fs::remove_all(dir);
}

}  // namespace

#endif  // PTZ_CALIB_HAVE_HARDWARE
