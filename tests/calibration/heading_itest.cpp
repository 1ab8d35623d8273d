// Heading from surveyed landmarks (calibration/heading.hpp) on a fit of recorded real-protocol
// pairs (tests/calibration/data/false_minimum_pairs.json, default scenario): without a heading the
// fitted frame is the master base frame, 14 mrad (the master's pan zero, 0.8 deg) and a few mrad
// of level off ENU; with two landmarks sighted through the true master (what an operator measures
// pointing the master at them) the fitted master's rays agree with the true ones in ENU to the
// fit's own error. Landmarks sighted by both gimbals go into the fit as surveyed points and fix
// the slave as well. Also: the calibration file keeps the rotated rig, and bad landmarks are
// refused without touching an existing calibration file.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "calibration/app_sim_devices.hpp"
#include "calibration/fit_session.hpp"
#include "calibration/pointing_file.hpp"
#include "calibration/session_common.hpp"
#include "core/angles.hpp"
#include "tests/calibration/landmark_sightings.hpp"
#include "tests/calibration/quiet_ceres.hpp"
#include "tests/calibration/sigma_checks.hpp"
#include "tests/calibration/temp_dir.hpp"

namespace ptz::calibration {
namespace {

namespace fs = std::filesystem;
using test_landmarks::sight;
using test_landmarks::surveyed;

const std::string kPairs =
    std::string(PTZ_SOURCE_DIR) + "/tests/calibration/data/false_minimum_pairs.json";

sim::Scenario scenario() {
  return sim::load_scenario(std::string(PTZ_SIM_SCENARIO_DIR) + "/default.toml");
}

double world_ray_rms(const nlohmann::json& truth) {
  return truth["world_frame"]["master_ray_error_mrad"]["rms"].get<double>();
}

std::string temp_dir(const std::string& name) { return fresh_temp_dir("ptz_heading_", name); }

// The fixture's fit without landmarks, which the tests compare with.
const FitSessionResult& fit_without_landmarks() {
  static const FitSessionResult result = [] {
    FitSessionOptions o;
    o.pairs_file = kPairs;
    o.out_dir = temp_dir("none");
    FitSessionResult r = run_fit_session(o);
    fs::remove_all(o.out_dir);
    return r;
  }();
  return result;
}

// The fit's 1-sigmas (report.json rig_model_sigma) on these pairs, which leave much of the rig
// weakly determined (two tilts, 6 deg apart): computed (Ceres' own covariance, which drops no
// direction, called this Jacobian rank deficient; rig_fit.cpp scales before its rank test) and
// covering the errors against the truth.
TEST(HeadingSession, SigmasCoverTheErrorsOfAWeaklyDeterminedFit) {
  const FitSessionResult& plain = fit_without_landmarks();
  ASSERT_TRUE(plain.calibration.rig_model);
  const nlohmann::json& sigma = plain.report["rig_model_sigma"];
  ASSERT_FALSE(sigma.contains("error")) << sigma.dump();
  const nlohmann::json t = compare_with_scenario(*plain.calibration.rig_model, scenario());
  const auto& pp = t["master_principal_point_px"];
  expect_errors_within_3_sigma({
      {"master fx (px)",
       t["master_focal_px"]["fitted_fx"].get<double>() - t["master_focal_px"]["true"].get<double>(),
       sigma["master_camera"]["fx"].get<double>()},
      {"master cx (px)", pp["fitted"][0].get<double>() - pp["true"][0].get<double>(),
       sigma["master_camera"]["cx"].get<double>()},
      {"master cy (px)", pp["fitted"][1].get<double>() - pp["true"][1].get<double>(),
       sigma["master_camera"]["cy"].get<double>()},
      {"master tilt zero (mrad)", t["encoder_zeros_mrad"]["master_tilt_zero_error"].get<double>(),
       sigma["master"]["tilt_zero_mrad"].get<double>()},
      {"slave tilt zero (mrad)", t["encoder_zeros_mrad"]["slave_tilt_zero_error"].get<double>(),
       sigma["slave"]["tilt_zero_mrad"].get<double>()},
  });
}

TEST(HeadingSession, TwoLandmarksPutTheFittedRigIntoEnu) {
  const sim::Scenario s = scenario();
  const FitSessionResult& plain = fit_without_landmarks();
  ASSERT_TRUE(plain.calibration.rig_model);
  const double without = world_ray_rms(compare_with_scenario(*plain.calibration.rig_model, s));
  EXPECT_EQ(plain.report["heading"]["mode"], "none");

  FitSessionOptions o;
  o.pairs_file = kPairs;
  o.out_dir = temp_dir("two");
  o.landmarks = {sight(s, {60, 380, 0}), sight(s, {-260, 300, 20})};
  const FitSessionResult headed = run_fit_session(o);
  ASSERT_TRUE(headed.calibration.rig_model);
  const nlohmann::json truth = compare_with_scenario(*headed.calibration.rig_model, s);
  const double with = world_ray_rms(truth);
  std::printf(
      "master rays against the truth in ENU: rms %.2f mrad without a heading, %.2f with "
      "two landmarks; heading %s\n",
      without, with, headed.report["heading"].dump().c_str());
  EXPECT_GT(without, 10.0);  // the master's pan zero (14 mrad) is in it
  EXPECT_LT(with, 3.0);      // the fit's own error (aligned: 1.3 mrad) and the sightings'
  EXPECT_EQ(headed.report["heading"]["mode"], "rotation");
  for (const auto& e : headed.report["heading"]["landmark_error_after_mrad"]) {
    EXPECT_LT(e.get<double>(), 2.0);
  }
  // The file holds the rotated rig: loading it gives the same master rays.
  const LoadedPointing loaded = load_pointing_calibration(o.out_dir + "/calibration.json");
  const auto* rig = dynamic_cast<const core::RigModel*>(loaded.map.get());
  ASSERT_NE(rig, nullptr);
  EXPECT_NEAR(world_ray_rms(compare_with_scenario(*rig, s)), with, 1e-6);
  fs::remove_all(o.out_dir);
}

TEST(HeadingSession, SurveyedPointsSightedByBothGimbalsFixTheSlave) {
  const sim::Scenario s = scenario();
  const FitSessionResult& plain = fit_without_landmarks();
  ASSERT_TRUE(plain.calibration.rig_model);
  const nlohmann::json before = compare_with_scenario(*plain.calibration.rig_model, s);
  FitSessionOptions o;
  o.pairs_file = kPairs;
  o.out_dir = temp_dir("surveyed");
  o.landmarks = surveyed(s, test_landmarks::kDefaultScenarioLandmarks);
  ASSERT_EQ(o.landmarks.size(), 4u);
  const FitSessionResult r = run_fit_session(o);
  const nlohmann::json after = compare_with_scenario(*r.calibration.rig_model, s);
  std::printf("without surveyed points: %s\nwith: %s\nheading %s\n",
              before["world_frame"].dump().c_str(), after["world_frame"].dump().c_str(),
              r.report["heading"].dump().c_str());
  const nlohmann::json& w0 = before["world_frame"];
  const nlohmann::json& w = after["world_frame"];
  // Without them the frame is off ENU by the master's pan zero (14 mrad) and the slave's far
  // features leave it mrad off; with them both gimbals' pointing comes out in ENU.
  EXPECT_GT(std::abs(w0["master_centre_ray_az_el_error_mrad"][0].get<double>()), 5.0);
  EXPECT_GT(w0["slave_boresight_error_mrad"]["rms"].get<double>(), 5.0);
  for (const char* k : {"master_centre_ray_az_el_error_mrad", "slave_boresight_az_el_error_mrad"}) {
    for (int i = 0; i < 2; ++i) EXPECT_LT(std::abs(w[k][i].get<double>()), 0.3) << k << " " << i;
  }
  EXPECT_LT(w["master_ray_error_mrad"]["rms"].get<double>(), 1.0);
  EXPECT_LT(w["slave_boresight_error_mrad"]["rms"].get<double>(), 0.3);
  EXPECT_LT(w["slave_base_position_error_norm_mm"].get<double>(), 10.0);
  EXPECT_EQ(r.report["heading"]["mode"], "surveyed points in the fit");
  fs::remove_all(o.out_dir);
}

TEST(HeadingSession, LandmarksTooCloseTogetherAreRefusedAndTheFileKept) {
  const sim::Scenario s = scenario();
  FitSessionOptions o;
  o.pairs_file = kPairs;
  o.out_dir = temp_dir("close");
  fs::create_directories(o.out_dir);
  const std::string file = o.out_dir + "/calibration.json";
  std::ofstream(file) << "existing calibration\n";
  o.landmarks = {sight(s, {60, 380, 0}), sight(s, {62, 381, 0})};
  try {
    run_fit_session(o);
    ADD_FAILURE() << "two landmarks 0.3 deg apart were accepted";
  } catch (const SessionError& e) {
    EXPECT_NE(std::string(e.what()).find("landmarks 1 and 2 are less than 5 deg apart"),
              std::string::npos)
        << e.what();
  }
  std::ifstream in(file);
  std::stringstream text;
  text << in.rdbuf();
  EXPECT_EQ(text.str(), "existing calibration\n");
  fs::remove_all(o.out_dir);
}

}  // namespace
}  // namespace ptz::calibration
