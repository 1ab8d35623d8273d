// The fit session's outlier screen on recorded real-protocol pairs
// (tests/calibration/data/wrong_ground_match_pairs.json: a CI run of the protocol session whose
// daemon ranged only 27 % of the time within 2 sigma). Two of its points are wrong ground-plane
// matches (the slave centred on another patch): against the simulator's truth their records are
// 1.5-44 mrad off, but the first fit triangulates each record to a range of its own and so sees
// only one record of each above the 3 mrad limit. Left in, the linked records pulled the slave's
// tilt-axis skew 7 mrad off and its boresight 1.35 mrad rms. docs/calibration.md, "Outliers".
#include <gtest/gtest.h>

#include <filesystem>

#include "calibration/app_sim_devices.hpp"
#include "calibration/fit_session.hpp"
#include "tests/calibration/landmark_sightings.hpp"
#include "tests/calibration/quiet_ceres.hpp"
#include "tests/calibration/temp_dir.hpp"

namespace ptz::calibration {
namespace {

namespace fs = std::filesystem;

const std::string kPairs =
    std::string(PTZ_SOURCE_DIR) + "/tests/calibration/data/wrong_ground_match_pairs.json";

TEST(OutlierScreen, AWrongMatchGoesWithEveryRecordOfItsPoint) {
  const sim::Scenario s = sim::load_scenario(std::string(PTZ_SIM_SCENARIO_DIR) + "/default.toml");
  FitSessionOptions o;
  o.pairs_file = kPairs;
  o.out_dir = fresh_temp_dir("ptz_outlier_", "linked");
  // The protocol test's four surveyed landmarks, which put the slave's rays into ENU.
  o.landmarks = test_landmarks::surveyed(s, test_landmarks::kDefaultScenarioLandmarks);
  const FitSessionResult r = run_fit_session(o);
  ASSERT_TRUE(r.calibration.rig_model);
  const nlohmann::json& screen = r.report["outliers"];
  std::printf("outliers: %s\n", screen.dump().c_str());
  // The two wrong points, each with every one of its four records.
  EXPECT_GE(screen["points_removed"].get<int>(), 2);
  EXPECT_GE(screen["removed"].get<int>(), 8);
  const nlohmann::json t = compare_with_scenario(*r.calibration.rig_model, s);
  const nlohmann::json& w = t["world_frame"];
  std::printf("slave boresight in ENU: %s, slave tilt-axis skew error %.3f mrad\n",
              w["slave_boresight_error_mrad"].dump().c_str(),
              t["axis_errors_mrad"]["slave_tilt_axis_skew"].get<double>());
  // With only the records above the limit removed: 1.35 mrad rms and 7.0 mrad of skew.
  EXPECT_LT(w["slave_boresight_error_mrad"]["rms"].get<double>(), 0.3);
  EXPECT_LT(std::abs(t["axis_errors_mrad"]["slave_tilt_axis_skew"].get<double>()), 1.0);
  fs::remove_all(o.out_dir);
}

}  // namespace
}  // namespace ptz::calibration
