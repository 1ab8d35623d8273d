// Heading reference for a fitted rig: surveyed landmarks sighted by the master turn the fit's
// world frame (the master base frame, whose north and level no image can see) into the local ENU
// frame around the rig's surveyed point, so that azimuths, ENU positions and latitude/longitude
// come out right. One landmark fixes the yaw (the mount is taken as level); two or more, at least
// kMinLandmarkSeparationRad apart as seen from the master, fix the whole rotation (Wahba, SVD).
// docs/calibration.md, "Heading".
#pragma once

#include <Eigen/Core>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "core/gimbal.hpp"
#include "core/pointing_map.hpp"

namespace ptz::calibration {

// Two landmarks closer than this (seen from the master) leave the rotation about them free.
constexpr double kMinLandmarkSeparationRad = 0.0873;  // 5 deg

// A surveyed point and where the master saw it; optionally the slave's encoder angles with the
// point centred in its image. Sighted by both, the point goes into the rig fit
// (RigFitOptions::surveyed_points), where it also fixes the slave; by the master only, it gives
// the fitted rig its heading afterwards (fit_heading).
struct LandmarkSighting {
  Eigen::Vector3d enu_m =
      Eigen::Vector3d::Zero();  // ENU from the master's pan/tilt axis intersection
  core::JointAngles master;     // master encoder angles of the sighting
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();  // landmark's master pixel
  std::optional<core::JointAngles> slave;           // slave encoder angles, point centred
};

// Parses "E,N,U@PAN_DEG,TILT_DEG@U_PX,V_PX[@SLAVE_PAN_DEG,SLAVE_TILT_DEG]" (metres, degrees,
// pixels). Throws SessionError naming the text and what is wrong.
LandmarkSighting parse_landmark(const std::string& text);

// A landmark for `pairs` to sight: its survey, where the master looks to see it and, if known, its
// master pixel there (else the operator picks it in manual mode); the slave's sighting is measured.
struct LandmarkTarget {
  Eigen::Vector3d enu_m = Eigen::Vector3d::Zero();
  core::JointAngles master;
  std::optional<Eigen::Vector2d> pixel;
};

// Parses "E,N,U@PAN_DEG,TILT_DEG[@U_PX,V_PX]". Throws SessionError naming the text.
LandmarkTarget parse_landmark_target(const std::string& text);

struct HeadingFit {
  Eigen::Matrix3d world_from_fit = Eigen::Matrix3d::Identity();
  std::string mode;  // "yaw" (one landmark) or "rotation" (two or more)
  // Angle between each landmark's master ray and its surveyed direction (mrad).
  std::vector<double> before_mrad, after_mrad;
};

// Throws SessionError (naming the landmark) when a sighting's pixel does not unproject, a landmark
// sits at the master, or two or more landmarks are too close together for a rotation.
HeadingFit fit_heading(const core::RigModel& fitted, std::span<const LandmarkSighting> landmarks);

// Angle between each landmark's master ray through `model` and the direction from the ray's
// origin to the landmark (mrad); NaN where the pixel does not unproject.
std::vector<double> landmark_ray_errors_mrad(const core::RigModel& model,
                                             std::span<const LandmarkSighting> landmarks);

// `fitted` with both gimbal bases (and its plane) rotated into the world frame. `world_plane`,
// when given, replaces the plane: a ground plane defined by the master's height is level in the
// world, not in the fit's frame.
std::shared_ptr<core::RigModel> rotate_world(const core::RigModel& fitted,
                                             const Eigen::Matrix3d& world_from_fit,
                                             const std::optional<core::Plane>& world_plane);

}  // namespace ptz::calibration
