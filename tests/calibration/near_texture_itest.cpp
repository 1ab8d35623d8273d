// The slave side of the rig needs near features (docs/calibration.md, "Near ground for the slave
// side"): on config/calib-sim-near.toml (the default scenario's rig over rough, textured ground
// down to -45 deg) an in-process `pairs` session on the virtual clock finds correspondences on the
// ground 15-50 m away (ground-plane template warp, distinct-peak ambiguity test), and `fit` on
// them recovers the slave's base position far better than the far-only default scene does.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>

#include "calibration/app_sim_devices.hpp"
#include "calibration/fit_session.hpp"
#include "calibration/pairs_session.hpp"
#include "core/angles.hpp"
#include "tests/calibration/temp_dir.hpp"

namespace ptz::calibration {
namespace {

namespace fs = std::filesystem;

std::string temp_dir(const std::string& name) { return fresh_temp_dir("ptz_near_calib_", name); }

// A bound the far-only default scene does not meet (docs/calibration.md: slave base 50-180 mm in
// every session measured there; the same near scene without the ground-plane warp, the
// distinct-peak test and the rough ground texture: 39 pairs, none on the ground, 108 mm).
constexpr double kSlaveBaseBoundMm = 30.0;

TEST(NearTextureCalibration, NearGroundPinsTheSlaveBase) {
  const sim::Scenario scenario =
      sim::load_scenario(std::string(PTZ_SOURCE_DIR) + "/config/calib-sim-near.toml");
  SimRigDevices sim(scenario);
  RigDevices devices = sim.devices();
  SimNominalOptions no;
  no.survey_error_m = {0.004, -0.006, 0.003};  // tape survey of the slave position, a few mm off
  const RigNominal nominal = sim_nominal(scenario, no);
  PairsOptions po;
  po.grid.pan_min_rad = core::deg_to_rad(-30);
  po.grid.pan_step_rad = core::deg_to_rad(30);
  po.grid.pan_count = 3;
  po.grid.tilt_min_rad = core::deg_to_rad(-14);
  po.grid.tilt_step_rad = core::deg_to_rad(7);
  po.grid.tilt_count = 2;
  po.out_dir = temp_dir("pairs");
  const PairsResult pr = run_pairs_session(devices, nominal, po);
  const int primary = pr.report["correspondences"].get<int>();
  int lower_half = 0;
  for (int k = 0; k < primary; ++k) {
    if (pr.pairs[k].c.master_pixel.y() > 0.5 * nominal.master_height) ++lower_half;
  }
  std::printf(
      "pairs: %d correspondences (%d features, %d rejected), %d in the lower half of the master "
      "image, %d with the ground-plane warp, %d linked, %.3f s per correspondence\n",
      primary, pr.features_tried, pr.features_rejected, lower_half,
      pr.report["ground_plane_warps"].get<int>(), pr.linked, pr.seconds_per_correspondence);
  for (const auto& w : pr.warnings) std::printf("  warning: %s\n", w.c_str());
  // The ground is matched (before the plane warp and the distinct-peak test: none below the
  // backdrop band).
  EXPECT_GE(lower_half, 10);
  EXPECT_GE(pr.report["ground_plane_warps"].get<int>(), 10);

  FitSessionOptions fo;
  fo.pairs_file = po.out_dir + "/pairs.json";
  fo.out_dir = temp_dir("fit");
  const FitSessionResult fr = run_fit_session(fo);
  ASSERT_TRUE(fr.calibration.rig_model) << fr.report.dump(1);
  EXPECT_TRUE(fr.scene_has_depth);  // ground 15-50 m and the 100-900 m backdrop
  const nlohmann::json t = compare_with_scenario(*fr.calibration.rig_model, scenario);
  const auto& zeros = t["encoder_zeros_mrad"];
  const double base = t["slave_base_position_error_norm_mm"].get<double>();
  std::printf("truth: %s\n", t.dump(1).c_str());
  std::printf(
      "slave base error %.1f mm (bound %.1f); slave pan zero error %.3f mrad (base yaw), %.3f mrad "
      "(boresight at tilt 0), slave tilt zero error %.3f mrad: printed, not asserted (goal 0.1)\n",
      base, kSlaveBaseBoundMm, zeros["slave_pan_zero_error"].get<double>(),
      zeros["slave_pan_zero_boresight_error"].get<double>(),
      zeros["slave_tilt_zero_error"].get<double>());
  EXPECT_LT(base, kSlaveBaseBoundMm);
  EXPECT_LT(std::abs(t["master_focal_px"]["error_fraction_fx"].get<double>()), 0.002);
  EXPECT_LT(std::abs(t["master_focal_px"]["error_fraction_fy"].get<double>()), 0.002);
}

}  // namespace
}  // namespace ptz::calibration
