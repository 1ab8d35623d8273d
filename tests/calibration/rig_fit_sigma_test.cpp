// The RigModel fit's parameter sigmas (RigFitOptions::parameter_sigmas): checked against the
// scatter of the fitted master intrinsics over independent noise draws of one synthetic rig,
// and against what they must be by construction (gauge-fixed parameters 0, more data smaller).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "calibration/pointing_fit.hpp"
#include "calibration/synthetic_rig.hpp"

namespace ptz::calibration {
namespace {

RigFitResult fit_with_sigmas(const SyntheticRig& rig, const core::LutGrid& grid,
                             std::uint64_t noise_seed) {
  std::mt19937_64 rng(noise_seed);
  const auto data = rig.record(grid, rng);
  // No chessboard prior: the intrinsics' sigmas are then the correspondences' own.
  RigFitOptions o = rig.rig_fit_options(OffsetUse::kFold, /*chessboard_prior=*/false);
  o.parameter_sigmas = true;
  return fit_rig_model(data, o);
}

SyntheticRig make_rig() {
  SyntheticRigOptions o;
  o.seed = 5;
  return SyntheticRig(o);
}

TEST(RigFitSigmas, IntrinsicsSigmasMatchTheirScatterOverNoiseDraws) {
  const SyntheticRig rig = make_rig();
  const core::LutGrid grid = rig.grid(5.0);
  const core::Pinhole truth = rig.master_camera().pinhole();
  constexpr int kDraws = 12;
  // z = (fitted - true) / sigma for fx, fy, cx, cy.
  double sum_z2[4] = {};
  for (int d = 0; d < kDraws; ++d) {
    const RigFitResult r = fit_with_sigmas(rig, grid, 1000 + d);
    ASSERT_TRUE(r.ok()) << r.error;
    ASSERT_TRUE(r.sigmas.has_value());
    ASSERT_TRUE(r.sigmas->error.empty()) << r.sigmas->error;
    const core::Pinhole fitted = r.map->master_camera().pinhole();
    const core::Pinhole& s = r.sigmas->master_pinhole;
    const double err[4] = {fitted.fx - truth.fx, fitted.fy - truth.fy, fitted.cx - truth.cx,
                           fitted.cy - truth.cy};
    const double sig[4] = {s.fx, s.fy, s.cx, s.cy};
    for (int i = 0; i < 4; ++i) {
      ASSERT_TRUE(std::isfinite(sig[i]) && sig[i] > 0) << i;
      sum_z2[i] += (err[i] / sig[i]) * (err[i] / sig[i]);
    }
    if (d == 0) {
      std::printf("[ sigmas   ] fx %.3f fy %.3f cx %.3f cy %.3f px, variance factor %.3f\n", s.fx,
                  s.fy, s.cx, s.cy, r.sigmas->variance_factor);
    }
  }
  const char* names[4] = {"fx", "fy", "cx", "cy"};
  for (int i = 0; i < 4; ++i) {
    const double rms_z = std::sqrt(sum_z2[i] / kDraws);
    std::printf("[ scatter  ] %s: rms of error/sigma over %d draws %.2f\n", names[i], kDraws,
                rms_z);
    // 12 draws: the rms of 12 unit normals is within [0.55, 1.45] with ~99 % probability; a
    // sigma off by 2x either way falls outside.
    EXPECT_GT(rms_z, 0.45) << names[i] << ": sigma too large for its scatter";
    EXPECT_LT(rms_z, 1.8) << names[i] << ": sigma too small for its scatter";
  }
}

TEST(RigFitSigmas, GaugeParametersAreZeroAndMoreDataShrinkTheRest) {
  const SyntheticRig rig = make_rig();
  const RigFitResult coarse = fit_with_sigmas(rig, rig.grid(10.0), 7);
  const RigFitResult fine = fit_with_sigmas(rig, rig.grid(2.5), 7);
  ASSERT_TRUE(coarse.ok() && fine.ok()) << coarse.error << fine.error;
  ASSERT_TRUE(coarse.sigmas && fine.sigmas);
  const RigParameterSigmas& c = *coarse.sigmas;
  const RigParameterSigmas& f = *fine.sigmas;
  // The fit's frame is the master base: its pan zero and pan-axis tilt are not parameters.
  EXPECT_EQ(c.master_offsets.pan_zero_rad, 0.0);
  EXPECT_EQ(c.master_offsets.pan_axis_tilt_x_rad, 0.0);
  EXPECT_EQ(c.slave_offsets.pan_zero_rad, 0.0);
  // No surveyed points: no rotation into ENU.
  EXPECT_EQ(c.world_rotation_rad.norm(), 0.0);
  // 9 and 81 nodes (9 points each): the data-driven sigmas shrink.
  std::printf(
      "[ sigmas   ] 3x3 / 9x9 nodes: fx %.3f / %.3f px, cy %.3f / %.3f px, master tilt "
      "zero %.4f / %.4f mrad\n",
      c.master_pinhole.fx, f.master_pinhole.fx, c.master_pinhole.cy, f.master_pinhole.cy,
      1e3 * c.master_offsets.tilt_zero_rad, 1e3 * f.master_offsets.tilt_zero_rad);
  EXPECT_LT(f.master_pinhole.fx, 0.7 * c.master_pinhole.fx);
  EXPECT_LT(f.master_pinhole.cy, 0.7 * c.master_pinhole.cy);
  EXPECT_LT(f.master_offsets.tilt_zero_rad, c.master_offsets.tilt_zero_rad);
}

TEST(RigFitSigmas, ParametersThePriorDecidesAreListed) {
  const SyntheticRig rig = make_rig();
  std::mt19937_64 rng(3);
  const auto data = rig.record(rig.grid(5.0), rng);
  RigFitOptions o = rig.rig_fit_options(OffsetUse::kFold, /*chessboard_prior=*/false);
  o.parameter_sigmas = true;
  // A camera offset prior of 10 um: far tighter than anything 150 m away can show.
  o.offset_position_sigma_m = 1e-5;
  const RigFitResult r = fit_rig_model(data, o);
  ASSERT_TRUE(r.ok() && r.sigmas && r.sigmas->error.empty()) << r.error;
  const auto& listed = r.sigmas->set_by_prior;
  auto has = [&](const std::string& name) {
    return std::find(listed.begin(), listed.end(), name) != listed.end();
  };
  for (const char* name : {"master camera offset x", "master camera offset y",
                           "master camera offset z", "slave camera offset x"}) {
    EXPECT_TRUE(has(name)) << name;
  }
  // Without a chessboard the focal length has no prior: the data alone set it.
  EXPECT_FALSE(has("master camera fx"));
  EXPECT_FALSE(has("master tilt zero"));
}

// Without a survey, a rangefinder, a drawing or the plane tie nothing fixes the scale: the
// baseline, the camera offsets and the points scaled together leave every ray as it is. The
// sigmas then refuse, naming the free combination, instead of reporting a huge or meaningless
// number.
TEST(RigFitSigmas, AFreeCombinationIsNamedNotReported) {
  const SyntheticRig rig = make_rig();
  std::mt19937_64 rng(3);
  const auto data = rig.record(rig.grid(5.0), rng);
  RigFitOptions o = rig.rig_fit_options(OffsetUse::kFold, /*chessboard_prior=*/false);
  o.parameter_sigmas = true;
  constexpr double kNoPrior = 1e9;  // metres: a prior that says nothing
  o.baseline_sigma_m = o.slave_base_sigma_m = o.offset_position_sigma_m = kNoPrior;
  o.plane_distance_sigma_m = o.plane_sigma_m = kNoPrior;
  const RigFitResult r = fit_rig_model(data, o);
  ASSERT_TRUE(r.ok()) << r.error;
  ASSERT_TRUE(r.sigmas.has_value());
  std::printf("[ free     ] %s\n", r.sigmas->error.c_str());
  EXPECT_NE(r.sigmas->error.find("leave a combination of parameters free"), std::string::npos)
      << r.sigmas->error;
  // The scale's largest components, among them the slave base along the baseline (east).
  EXPECT_NE(r.sigmas->error.find("slave base position x"), std::string::npos) << r.sigmas->error;
  // The same data with the survey's baseline: determined.
  o.baseline_sigma_m = 0.01;
  const RigFitResult surveyed = fit_rig_model(data, o);
  ASSERT_TRUE(surveyed.ok() && surveyed.sigmas) << surveyed.error;
  EXPECT_TRUE(surveyed.sigmas->error.empty()) << surveyed.sigmas->error;
}

}  // namespace
}  // namespace ptz::calibration
