// The slave side of the rig needs near features (docs/calibration.md, "Near ground for the slave
// side"): on config/calib-sim-near.toml (the default scenario's rig over rough, textured ground
// down to -45 deg) an in-process `pairs` session on the virtual clock finds correspondences on the
// ground 15-50 m away (ground-plane template warp, distinct-peak ambiguity test), and `fit` on
// them recovers the slave's base position far better than the far-only default scene does. And
// surveyed ground markers sighted in the same session (`pairs --landmark`, the operator's pixel,
// the slave measured through the session) put the fitted rig into ENU.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>

#include "calibration/app_sim_devices.hpp"
#include "calibration/fit_session.hpp"
#include "calibration/pairs_session.hpp"
#include "calibration/session_common.hpp"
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

sim::Scenario near_scenario() {
  return sim::load_scenario(std::string(PTZ_SOURCE_DIR) + "/config/calib-sim-near.toml");
}

// The near scenario's rig in process, and what the session knows of it beforehand.
struct NearRig {
  sim::Scenario scenario = near_scenario();
  SimRigDevices sim{scenario};
  RigDevices devices = sim.devices();
  RigNominal nominal = [this] {
    SimNominalOptions no;
    no.survey_error_m = {0.004, -0.006, 0.003};  // tape survey of the slave position, mm off
    return sim_nominal(scenario, no);
  }();
};

PairsOptions near_pairs_options(const std::string& out) {
  PairsOptions po;
  po.grid.pan_min_rad = core::deg_to_rad(-30);
  po.grid.pan_step_rad = core::deg_to_rad(30);
  po.grid.pan_count = 3;
  po.grid.tilt_min_rad = core::deg_to_rad(-14);
  po.grid.tilt_step_rad = core::deg_to_rad(7);
  po.grid.tilt_count = 2;
  po.out_dir = temp_dir(out);
  return po;
}

TEST(NearTextureCalibration, NearGroundPinsTheSlaveBase) {
  NearRig rig;
  const sim::Scenario& scenario = rig.scenario;
  const RigNominal& nominal = rig.nominal;
  PairsOptions po = near_pairs_options("pairs");
  const PairsResult pr = run_pairs_session(rig.devices, nominal, po);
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

// Four survey markers on the ground 18-55 m from the master, at four azimuths (ENU from the
// master's pan/tilt axis intersection; the ground is 8 m below it).
const std::vector<Eigen::Vector3d> kGroundMarkers = {
    {-10.32, 14.74, -8.0}, {-6.95, 39.39, -8.0}, {6.47, 24.15, -8.0}, {35.35, 42.13, -8.0}};

// The operator of manual mode: accepts every node's features as the detector picked them and
// clicks each marker where it shows, first in the master image, then in the slave's (the
// simulator's true projection at the image's measured encoder angles, standing in for the
// operator's eye; 0.3 px of click noise in each).
class MarkerOperator final : public FeatureReviewer {
 public:
  explicit MarkerOperator(const sim::Scenario& s) : s_(s) {}
  FeatureReview review(const FeatureReviewRequest& r) override {
    FeatureReview rv;
    std::string error;
    EXPECT_TRUE(apply_review_line("", r, &rv, &error)) << error;
    return rv;
  }
  std::optional<Eigen::Vector2d> pick_landmark(const LandmarkPickRequest& r) override {
    const Eigen::Vector3d world = s_.master.position_m + kGroundMarkers.at(r.index - 1);
    const bool slave = r.view == LandmarkView::kSlave;
    const auto seen =
        slave ? sight_in_slave(s_, r.joints, world) : sight_landmark(s_, r.joints, world);
    EXPECT_TRUE(seen.has_value()) << "marker " << r.index << " not in the image";
    if (!seen) return std::nullopt;
    char line[64];
    std::snprintf(line, sizeof line, "%.2f,%.2f", seen->x() + click_(rng_),
                  seen->y() + click_(rng_));
    std::optional<Eigen::Vector2d> pixel;
    std::string error;
    EXPECT_TRUE(apply_landmark_line(line, r, &pixel, &error)) << line << ": " << error;
    if (slave && pixel)
      slave_click_offsets_px.push_back(*seen - Eigen::Vector2d(r.grey.cols, r.grey.rows) / 2);
    return pixel;
  }
  // Where each marker was in the slave image after the slave centred the master's patch.
  std::vector<Eigen::Vector2d> slave_click_offsets_px;

 private:
  const sim::Scenario& s_;
  std::mt19937 rng_{5};
  std::normal_distribution<double> click_{0.0, 0.3};
};

// Master encoder angles that put an ENU point (from the master) in the central half of its image.
core::JointAngles master_looking_at(const sim::Scenario& s, const Eigen::Vector3d& enu_m) {
  const sim::CameraSpec* mc = s.camera("master");
  for (double tilt_deg : {-14.0, -20.0, -8.0, -26.0}) {
    for (double pan_deg = -60; pan_deg <= 60; pan_deg += 2) {
      const core::JointAngles j{core::deg_to_rad(pan_deg), core::deg_to_rad(tilt_deg)};
      const auto px = sight_landmark(s, j, s.master.position_m + enu_m);
      if (px && std::abs(px->x() / mc->width - 0.5) < 0.25 &&
          std::abs(px->y() / mc->height - 0.5) < 0.25) {
        return j;
      }
    }
  }
  ADD_FAILURE() << "marker " << enu_m.transpose() << " not seen by the master";
  return {};
}

TEST(NearTextureCalibration, GroundMarkersSightedInThePairsSessionPutTheRigIntoEnu) {
  NearRig rig;
  const sim::Scenario& scenario = rig.scenario;
  PairsOptions po = near_pairs_options("marker_pairs");
  std::mt19937 rng(9);
  std::normal_distribution<double> survey(0.0, 0.005);  // 5 mm per axis
  for (const Eigen::Vector3d& m : kGroundMarkers) {
    LandmarkTarget t;
    t.enu_m = m + Eigen::Vector3d(survey(rng), survey(rng), survey(rng));
    t.master = master_looking_at(scenario, m);
    po.landmarks.push_back(t);  // no pixel: the operator clicks it
  }
  MarkerOperator operator_eye(scenario);
  const PairsResult pr = run_pairs_session(rig.devices, rig.nominal, po, &operator_eye);
  for (const auto& w : pr.warnings) std::printf("  warning: %s\n", w.c_str());
  ASSERT_EQ(pr.landmarks.size(), kGroundMarkers.size());
  EXPECT_EQ(pr.report["landmarks_sighted"], 4);
  EXPECT_EQ(pr.report["landmarks_placed_in_slave_image"], 4);
  for (size_t k = 0; k < operator_eye.slave_click_offsets_px.size(); ++k) {
    std::printf("marker %zu: %.1f, %.1f slave px from the image centre after the centring\n", k + 1,
                operator_eye.slave_click_offsets_px[k].x(),
                operator_eye.slave_click_offsets_px[k].y());
  }
  // The slave's measured sightings against where the true slave centres each marker.
  for (size_t k = 0; k < pr.landmarks.size(); ++k) {
    const auto truth = centre_slave_on(scenario, scenario.master.position_m + kGroundMarkers[k],
                                       *pr.landmarks[k].slave);
    ASSERT_TRUE(truth.has_value());
    const double dp = core::angle_diff(pr.landmarks[k].slave->pan_rad, truth->pan_rad) * 1e3;
    const double dt = (pr.landmarks[k].slave->tilt_rad - truth->tilt_rad) * 1e3;
    std::printf("marker %zu: slave sighting off the truth by pan %.3f, tilt %.3f mrad\n", k + 1, dp,
                dt);
    // The master click alone (0.3 px) left the slave 0.09-0.48 mrad off; the slave click,
    // 0.02-0.06.
    EXPECT_LT(std::hypot(dp, dt), 0.1) << "marker " << k + 1;
  }

  // fit takes the markers from pairs.json; the same pairs without them for comparison.
  FitSessionOptions fo;
  fo.pairs_file = po.out_dir + "/pairs.json";
  fo.out_dir = temp_dir("marker_fit");
  const FitSessionResult with = run_fit_session(fo);
  ASSERT_TRUE(with.calibration.rig_model);
  EXPECT_EQ(with.report["heading"]["mode"], "surveyed points in the fit");
  EXPECT_EQ(with.report["heading"]["landmarks_from"], "pairs.json");
  PairsFile plain = read_pairs_file(fo.pairs_file);
  ASSERT_EQ(plain.landmarks.size(), 4u);
  write_json_atomic(fo.out_dir + "/pairs_without_markers.json",
                    pairs_to_json(plain.pairs, plain.nominal, plain.grid));
  fo.pairs_file = fo.out_dir + "/pairs_without_markers.json";
  fo.out_dir = temp_dir("marker_fit_plain");
  const FitSessionResult without = run_fit_session(fo);
  ASSERT_TRUE(without.calibration.rig_model);
  const nlohmann::json w =
      compare_with_scenario(*with.calibration.rig_model, scenario)["world_frame"];
  const nlohmann::json w0 =
      compare_with_scenario(*without.calibration.rig_model, scenario)["world_frame"];
  std::printf("world frame without markers: %s\nwith: %s\nheading: %s\n", w0.dump().c_str(),
              w.dump().c_str(), with.report["heading"].dump().c_str());
  // Without them the world frame is the master base (its pan zero 0.8 deg = 14 mrad off north)
  // and both gimbals point 12-14 mrad off in ENU. With them (measured: master centre ray -0.72 /
  // -0.35 mrad, slave boresight -0.21 / -0.34 mrad, rms 0.62 over its joint range) the rest is the
  // fit's own error on this near scene, where the master camera offset (11 mm fitted, 0 in the
  // renderer) moves the rays of markers 18-55 m away (docs/calibration.md, "Landmarks in pairs").
  EXPECT_GT(std::abs(w0["master_centre_ray_az_el_error_mrad"][0].get<double>()), 5.0);
  EXPECT_GT(w0["slave_boresight_error_mrad"]["rms"].get<double>(), 5.0);
  for (const char* k : {"master_centre_ray_az_el_error_mrad", "slave_boresight_az_el_error_mrad"}) {
    for (int i = 0; i < 2; ++i) EXPECT_LT(std::abs(w[k][i].get<double>()), 1.5) << k << " " << i;
  }
  EXPECT_LT(w["slave_boresight_error_mrad"]["rms"].get<double>(), 1.3);
}

}  // namespace
}  // namespace ptz::calibration
