// The RigModel fit's plane-orientation prior (RigFitOptions::plane_orientation_prior): with every
// correspondence on one wall and a horizontal baseline, the wall's tilt about the baseline trades
// against the slave's tilt-axis skew (docs/pointing-map.md); knowing the wall is vertical removes
// that degeneracy and with it the off-plane error it causes.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <stdexcept>

#include "calibration/pointing_fit.hpp"
#include "calibration/synthetic_rig.hpp"

namespace ptz::calibration {
namespace {

// The synthetic wall is the plane y = plane distance.
double plane_tilt_rad(const core::RigModel& m) {
  const Eigen::Vector3d n = m.plane().normal;
  return std::atan2(n.cross(Eigen::Vector3d::UnitY()).norm(), n.y());
}

// RMS pointing error with the *exact* range at `factor` x the plane distance: the model's own
// error off the plane, without range noise.
double exact_range_rms(const core::PointingMap& map, const SyntheticRig& rig, double factor) {
  std::mt19937_64 rng(77);
  const auto set = rig.eval_set(300, factor, 0.0, rng);
  double sum = 0;
  for (auto s : set) {
    s.query.range = core::RangeEstimate{s.true_range_m, 0.0};
    const core::PointingResult r = map.query(s.query);
    EXPECT_TRUE(r.usable());
    const double e = rig.pointing_error_rad(r.slave, s.target_in_world);
    sum += e * e;
  }
  return std::sqrt(sum / set.size());
}

struct Fits {
  RigFitResult free, vertical;
};

class RigFitPriorTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    SyntheticRigOptions o;
    o.seed = 5;
    rig_ = new SyntheticRig(o);
    std::mt19937_64 rng(9);
    const auto data = rig_->record(rig_->grid(5.0), rng);
    RigFitOptions ro = rig_->rig_fit_options(OffsetUse::kFold);
    fits_ = new Fits;
    fits_->vertical = fit_rig_model(data, ro);
    ro.plane_orientation_prior.reset();
    fits_->free = fit_rig_model(data, ro);
  }
  static void TearDownTestSuite() {
    delete rig_;
    delete fits_;
  }
  static SyntheticRig* rig_;
  static Fits* fits_;
};
SyntheticRig* RigFitPriorTest::rig_ = nullptr;
Fits* RigFitPriorTest::fits_ = nullptr;

TEST_F(RigFitPriorTest, SyntheticRigOptionsSayTheWallIsVertical) {
  const auto ro = rig_->rig_fit_options(OffsetUse::kFold);
  ASSERT_TRUE(ro.plane_orientation_prior.has_value());
  EXPECT_EQ(ro.plane_orientation_prior->relation, PlaneOrientationPrior::Relation::kPerpendicular);
  EXPECT_EQ(ro.plane_orientation_prior->axis, Eigen::Vector3d::UnitZ());
}

TEST_F(RigFitPriorTest, WithoutThePriorThePlaneTiltIsFree) {
  // The degeneracy this prior exists for: the fit is exact on its own plane, but the plane is
  // tilted and the slave's skew compensates, so a true range points wrong.
  ASSERT_TRUE(fits_->free.ok()) << fits_->free.error;
  const core::RigModel& m = *fits_->free.map;
  EXPECT_GT(plane_tilt_rad(m), 0.03);  // measured 60 mrad (3.4 deg); the bench's data: 9-13 deg
  const double skew_error =
      m.rig().slave.offsets().tilt_axis_skew_rad - rig_->truth().slave.offsets().tilt_axis_skew_rad;
  EXPECT_GT(std::abs(skew_error), 0.5e-3);
  // Exact on its own plane, but not on the true one (a perfect range along the ray).
  EXPECT_LT(fits_->free.rms_slave_rad, 0.1e-3);
  EXPECT_GT(exact_range_rms(m, *rig_, 1.0), 0.05e-3);
}

TEST_F(RigFitPriorTest, VerticalWallPriorRemovesTheTiltSkewDegeneracy) {
  ASSERT_TRUE(fits_->vertical.ok()) << fits_->vertical.error;
  const core::RigModel& m = *fits_->vertical.map;
  // The prior's 1-sigma is 1 deg (17 mrad); the data pin the plane far closer once the skew is
  // tied: only the master's levelling error (1.2 mrad) and the noise remain.
  EXPECT_LT(plane_tilt_rad(m), 0.01);
  const double skew_error =
      m.rig().slave.offsets().tilt_axis_skew_rad - rig_->truth().slave.offsets().tilt_axis_skew_rad;
  EXPECT_LT(std::abs(skew_error), 0.4e-3);
  // Off the plane with a perfect range only the survey-limited translation/rotation trade is left.
  EXPECT_LT(exact_range_rms(m, *rig_, 0.5), 0.2e-3);
  EXPECT_LT(exact_range_rms(m, *rig_, 10.0), 0.15e-3);
  EXPECT_LT(exact_range_rms(m, *rig_, 1.0), 0.05e-3);
}

TEST_F(RigFitPriorTest, KnownNormalPriorAlsoFixesTheTilt) {
  // A wall of surveyed azimuth: the whole normal known (relation kParallel).
  std::mt19937_64 rng(9);
  const auto data = rig_->record(rig_->grid(5.0), rng);
  RigFitOptions ro = rig_->rig_fit_options(OffsetUse::kFold);
  ro.plane_orientation_prior = PlaneOrientationPrior{PlaneOrientationPrior::Relation::kParallel,
                                                     Eigen::Vector3d::UnitY(), 0.0175};
  const RigFitResult r = fit_rig_model(data, ro);
  ASSERT_TRUE(r.ok()) << r.error;
  EXPECT_LT(plane_tilt_rad(*r.map), 0.01);
  EXPECT_LT(exact_range_rms(*r.map, *rig_, 0.5), 0.2e-3);
}

TEST_F(RigFitPriorTest, BadPriorOptionsAreRejected) {
  RigFitOptions ro = rig_->rig_fit_options(OffsetUse::kFold);
  ro.plane_orientation_prior->sigma_rad = 0.0;
  EXPECT_THROW(ro.check(), std::invalid_argument);
  ro = rig_->rig_fit_options(OffsetUse::kFold);
  ro.plane_orientation_prior->axis = Eigen::Vector3d::Zero();
  EXPECT_THROW(ro.check(), std::invalid_argument);
  ro = rig_->rig_fit_options(OffsetUse::kFold);
  ro.plane_residuals = false;  // no plane to orient
  EXPECT_THROW(ro.check(), std::invalid_argument);
}

}  // namespace
}  // namespace ptz::calibration

namespace ptz::calibration {
namespace {

// Range estimates that are Gaussian in range (a rangefinder's "+-5 %", as the synthetic rig's
// eval set draws them): the RigModel points at the minimum-mean-square inverse range, which beats
// pointing at the measured range (1/range_m is biased by ~(sigma/r)^2) on the same queries.
TEST(RigModelRangeNoise, GaussianInRangePointsAtTheBestInverseRange) {
  const SyntheticRig rig;
  const core::Plane wall{Eigen::Vector3d::UnitY(), rig.options().plane_distance_m, 0.0};
  const core::RigModel truth(rig.truth(), rig.master_camera_ptr(), wall);
  std::mt19937_64 rng(31);
  const auto set = rig.eval_set(20000, 0.5, 0.05, rng);
  double sum_range = 0, sum_inverse = 0, sum_exact = 0;
  for (const auto& s : set) {
    ASSERT_TRUE(s.query.range.has_value());
    ASSERT_EQ(s.query.range->noise, core::RangeNoise::kRange);
    core::PointingQuery q = s.query;
    const double e_range = rig.pointing_error_rad(truth.query(q).slave, s.target_in_world);
    q.range->noise = core::RangeNoise::kInverseRange;
    const double e_inverse = rig.pointing_error_rad(truth.query(q).slave, s.target_in_world);
    sum_range += e_range * e_range;
    sum_inverse += e_inverse * e_inverse;
    // A perfect range (sigma 0) is pointed at as given, whatever the noise kind.
    q.range = core::RangeEstimate{s.true_range_m, 0.0, core::RangeNoise::kRange};
    const double e_exact = rig.pointing_error_rad(truth.query(q).slave, s.target_in_world);
    sum_exact += e_exact * e_exact;
  }
  const double rms_range = std::sqrt(sum_range / set.size());
  const double rms_inverse = std::sqrt(sum_inverse / set.size());
  // B * 0.05 / 75 m ~ 1 mrad; the correction is worth ~0.5 % of it.
  EXPECT_GT(rms_inverse, 0.8e-3);
  EXPECT_LT(rms_range, rms_inverse * 0.998);
  EXPECT_GT(rms_range, rms_inverse * 0.97);
  EXPECT_LT(std::sqrt(sum_exact / set.size()), 1e-6);
}

}  // namespace
}  // namespace ptz::calibration
