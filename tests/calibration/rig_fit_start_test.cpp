// The RigModel fit's two starts (calibration/rig_fit.cpp) on recorded pairs that sent the plain
// start into a false minimum: a CI session of 2026-12-13 (default scenario, real protocols, 5 x 2
// master grid). With the fit's earlier settings (Huber loss at 3 sigma, camera offsets free within
// 50 mm) the plain start alone settled with both camera centres 0.3-0.4 m off their tilt axes and
// the slave base 0.76 m off its survey: final cost 243, held-out RMS 11.0 mrad (budget 7.1). The
// staged start reaches cost 38 and 0.43 mrad, and the lower cost is kept. With the session's
// defaults (probe at 3 sigma, models at 1 sigma, offsets within 20 mm, camera yaw within 2 mrad)
// the plain start is no longer trapped; both starts end near cost 39.
#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "calibration/fit_session.hpp"
#include "tests/calibration/quiet_ceres.hpp"

namespace ptz::calibration {
namespace {

namespace fs = std::filesystem;

const std::string kPairs =
    std::string(PTZ_SOURCE_DIR) + "/tests/calibration/data/false_minimum_pairs.json";

const nlohmann::json& candidate(const nlohmann::json& report, const std::string& model) {
  for (const auto& c : report["selection"]["candidates"]) {
    if (c["model"] == model) return c;
  }
  throw std::runtime_error("no candidate " + model + " in the report");
}

FitSessionResult fit(FitSessionOptions o, const fs::path& out) {
  fs::remove_all(out);
  o.pairs_file = kPairs;
  o.out_dir = out.string();
  return run_fit_session(o);
}

// The model's own numbers: in budget on held-out pairs, camera centres near their tilt axes.
void expect_a_good_rig_model(const FitSessionResult& r) {
  const nlohmann::json& rig = candidate(r.report, "RigModel");
  EXPECT_TRUE(rig["within_budget"].get<bool>()) << rig.dump();
  EXPECT_LT(rig["held_out"]["rms_mrad"].get<double>(), 1.0) << rig.dump();
  EXPECT_EQ(r.report["selection"]["recommended"], "RigModel");
  for (const char* gimbal : {"master", "slave"}) {
    const auto& offset = r.report["rig_model"][gimbal]["camera_offset_mm"];
    for (int i = 0; i < 3; ++i) {
      EXPECT_LT(std::abs(offset[i].get<double>()), 100.0) << gimbal << " camera offset " << i;
    }
  }
}

TEST(RigFitStart, TheLowerCostStartWinsOnPairsThatTrapThePlainStart) {
  const fs::path out = fs::temp_directory_path() / ("ptz_rig_fit_start_" + std::to_string(::getpid()));
  FitSessionOptions earlier;
  earlier.huber_sigmas = earlier.probe_huber_sigmas = 3.0;
  earlier.camera_offset_sigma_m = 0.05;
  earlier.camera_yaw_sigma_rad = 0.01;  // the 2 mrad camera-yaw prior also frees the plain start
  const FitSessionResult r = fit(earlier, out);
  ASSERT_TRUE(r.scene_has_depth);

  // The probe fit (all pairs, no plane) reports both starts; the staged one must have won here.
  const nlohmann::json& probe = r.report["depth_fit"];
  ASSERT_TRUE(probe["ok"].get<bool>()) << probe.dump();
  EXPECT_EQ(probe["start"], "staged") << probe.dump();
  const double plain = probe["start_final_costs"]["plain"].get<double>();
  const double staged = probe["start_final_costs"]["staged"].get<double>();
  EXPECT_LT(staged, 0.5 * plain) << probe.dump();
  expect_a_good_rig_model(r);
  fs::remove_all(out);
}

TEST(RigFitStart, WithTheSessionDefaultsTheLowerCostStartWinsAndTheModelIsGood) {
  const fs::path out = fs::temp_directory_path() / ("ptz_rig_fit_plain_" + std::to_string(::getpid()));
  const FitSessionResult r = fit(FitSessionOptions{}, out);
  ASSERT_TRUE(r.scene_has_depth);
  const nlohmann::json& probe = r.report["depth_fit"];
  ASSERT_TRUE(probe["ok"].get<bool>()) << probe.dump();
  // The winner is the start with the lower final cost (here the staged one: 71 against 425).
  const double plain = probe["start_final_costs"]["plain"].get<double>();
  const double staged = probe["start_final_costs"]["staged"].get<double>();
  EXPECT_EQ(probe["start"], plain <= staged ? "plain" : "staged") << probe.dump();
  expect_a_good_rig_model(r);
  fs::remove_all(out);
}

}  // namespace
}  // namespace ptz::calibration
