// Heading from landmarks (calibration/heading.hpp) on a rig with a known frame rotation: the
// landmarks' sightings are made through a rig rotated by a known yaw and tilt, fit_heading must
// return that rotation (two landmarks) or its yaw (one); and the --landmark parser's errors.
#include "calibration/heading.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include "calibration/session_common.hpp"
#include "core/angles.hpp"
#include "core/camera.hpp"

namespace ptz::calibration {
namespace {

core::RigModel rig_with_world(const Eigen::Matrix3d& world_from_base) {
  Eigen::Isometry3d master = Eigen::Isometry3d::Identity(), slave = Eigen::Isometry3d::Identity();
  master.linear() = world_from_base;
  slave.linear() = world_from_base;
  slave.translation() = world_from_base * Eigen::Vector3d(3, 0, 0);
  core::GimbalOffsets off;
  off.camera_offset_m = {0.02, 0.05, 0.08};
  core::Rig rig{core::GimbalKinematics(master, off), core::GimbalKinematics(slave, {})};
  auto cam = std::make_shared<core::BrownConradyCamera>(
      1280, 800, core::Pinhole{1100, 1100, 639.5, 399.5, 0}, core::BrownConrady{});
  core::Plane ground;
  ground.normal = Eigen::Vector3d::UnitZ();
  ground.offset_m = -8;
  return core::RigModel(rig, cam, ground);
}

// Sights `enu` with `truth`'s master at `joints`: the pixel it projects to.
LandmarkSighting sight(const core::RigModel& truth, const core::JointAngles& joints,
                       const Eigen::Vector3d& enu) {
  const Eigen::Isometry3d wc = truth.rig().master.world_from_camera(joints);
  const auto px = truth.master_camera().project(wc.inverse() * enu);
  EXPECT_TRUE(px.has_value());
  return {enu, joints, px.value_or(Eigen::Vector2d::Zero()), std::nullopt};
}

double angle_of(const Eigen::Matrix3d& r) { return Eigen::AngleAxisd(r).angle(); }

const Eigen::Matrix3d kTruthRotation =
    (Eigen::AngleAxisd(0.014, Eigen::Vector3d::UnitZ()) *
     Eigen::AngleAxisd(0.004, Eigen::Vector3d::UnitX()))
        .toRotationMatrix();

TEST(Heading, TwoLandmarksRecoverTheWholeRotation) {
  const core::RigModel truth = rig_with_world(kTruthRotation);
  const core::RigModel fitted = rig_with_world(Eigen::Matrix3d::Identity());
  const LandmarkSighting l[] = {sight(truth, {0.1, -0.03}, {60, 380, -8}),
                                sight(truth, {-0.7, 0.02}, {-260, 300, 12})};
  const HeadingFit h = fit_heading(fitted, l);
  EXPECT_EQ(h.mode, "rotation");
  EXPECT_LT(angle_of(h.world_from_fit.transpose() * kTruthRotation), 1e-6);
  for (double e : h.before_mrad) EXPECT_GT(e, 10.0);
  for (double e : h.after_mrad) EXPECT_LT(e, 1e-3);
  const auto rotated = rotate_world(fitted, h.world_from_fit, fitted.plane());
  EXPECT_LT((rotated->rig().slave.world_from_base().translation() -
             truth.rig().slave.world_from_base().translation())
                .norm(),
            1e-6);
  EXPECT_NEAR(rotated->plane().normal.z(), 1.0, 1e-12);  // the given world plane is kept
}

TEST(Heading, OneLandmarkFixesTheYawOnly) {
  const core::RigModel truth = rig_with_world(kTruthRotation);
  const core::RigModel fitted = rig_with_world(Eigen::Matrix3d::Identity());
  const LandmarkSighting l[] = {sight(truth, {0.1, -0.03}, {60, 380, -8})};
  const HeadingFit h = fit_heading(fitted, l);
  EXPECT_EQ(h.mode, "yaw");
  const Eigen::Vector3d z = h.world_from_fit * Eigen::Vector3d::UnitZ();
  EXPECT_NEAR(z.z(), 1.0, 1e-12);  // level kept
  // The yaw is what the landmark's azimuth says: within the 4 mrad tilt's effect on it.
  const double yaw = std::atan2(h.world_from_fit(1, 0), h.world_from_fit(0, 0));
  EXPECT_NEAR(yaw, 0.014, 1e-3);
  EXPECT_LT(h.after_mrad[0], h.before_mrad[0]);
}

TEST(Heading, BadInputNamesWhatIsWrong) {
  auto message = [](const std::string& text) -> std::string {
    try {
      parse_landmark(text);
    } catch (const SessionError& e) {
      return e.what();
    }
    return "";
  };
  const LandmarkSighting ok = parse_landmark("60,380,-8@10.5,-2@640,400");
  EXPECT_NEAR(ok.master.pan_rad, core::deg_to_rad(10.5), 1e-12);
  EXPECT_EQ(ok.pixel, Eigen::Vector2d(640, 400));
  EXPECT_NE(message("60,380,-8@10.5@640,400").find("needs 2 comma-separated numbers"),
            std::string::npos);
  EXPECT_NE(message("60,380,x@10.5,-2@640,400").find("'x'"), std::string::npos);
  EXPECT_NE(message("60,380,-8").find("expected E,N,U@PAN_DEG,TILT_DEG@U_PX,V_PX"),
            std::string::npos);
  EXPECT_NE(message("1,2,3@4,5@6,7@8,9@10").find("expected"), std::string::npos);
  EXPECT_NE(message("1,2,3@4,5@6,7@8").find("SLAVE_PAN_DEG,SLAVE_TILT_DEG needs 2"),
            std::string::npos);
  EXPECT_FALSE(ok.slave.has_value());
  const LandmarkSighting both = parse_landmark("60,380,-8@10.5,-2@640,400@9.5,-1.5");
  ASSERT_TRUE(both.slave.has_value());
  EXPECT_NEAR(both.slave->tilt_rad, core::deg_to_rad(-1.5), 1e-12);

  const core::RigModel fitted = rig_with_world(Eigen::Matrix3d::Identity());
  const LandmarkSighting at_master[] = {{Eigen::Vector3d(0.02, 0.05, 0.3), {0, 0}, {640, 400}, std::nullopt}};
  EXPECT_THROW(fit_heading(fitted, at_master), SessionError);
  EXPECT_THROW(fit_heading(fitted, std::span<const LandmarkSighting>()), SessionError);
}

}  // namespace
}  // namespace ptz::calibration
