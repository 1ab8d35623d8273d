// Surveyed landmarks sighted through the simulator's true rig, standing in for an operator's
// survey and sightings in the calibration tests (calibration/heading.hpp): the master pixel at a
// master pan that puts the landmark in the central half of the image, the slave centred on it, with
// the errors a real survey and sighting have (survey 5 mm per axis, master pixel 0.3 px, slave
// centring 0.05 mrad; seeded).
#pragma once

#include <gtest/gtest.h>

#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "calibration/app_sim_devices.hpp"
#include "calibration/heading.hpp"
#include "core/angles.hpp"

namespace ptz::calibration::test_landmarks {

// Four landmarks 40-300 m from the default scenario's master, at four azimuths (scenario ENU).
inline const std::vector<Eigen::Vector3d> kDefaultScenarioLandmarks = {
    {20, 35, 2}, {-60, 90, 5}, {150, 150, 10}, {300, -50, 20}};

// The master's sighting of a world point (tilt -2 deg); ENU relative to the master base.
inline LandmarkSighting sight(const sim::Scenario& s, const Eigen::Vector3d& world_m) {
  const sim::CameraSpec* mc = s.camera("master");
  for (double pan_deg = -178; pan_deg <= 180; pan_deg += 2) {
    const core::JointAngles j{core::deg_to_rad(pan_deg), core::deg_to_rad(-2.0)};
    const auto px = sight_landmark(s, j, world_m);
    if (px && std::abs(px->x() / mc->width - 0.5) < 0.25 &&
        std::abs(px->y() / mc->height - 0.5) < 0.25) {
      LandmarkSighting l;
      l.enu_m = world_m - s.master.position_m;
      l.master = j;
      l.pixel = *px;
      return l;
    }
  }
  ADD_FAILURE() << "landmark " << world_m.transpose() << " not seen by the master";
  return {};
}

// Sightings by both gimbals, with survey and sighting errors.
inline std::vector<LandmarkSighting> surveyed(const sim::Scenario& s,
                                              const std::vector<Eigen::Vector3d>& world_points) {
  std::mt19937 rng(7);
  std::normal_distribution<double> survey(0.0, 0.005), pixel(0.0, 0.3), centring(0.0, 5e-5);
  std::vector<LandmarkSighting> out;
  for (const Eigen::Vector3d& w : world_points) {
    LandmarkSighting l = sight(s, w);
    const auto slave = centre_slave_on(s, w, l.master);
    EXPECT_TRUE(slave.has_value()) << w.transpose();
    if (!slave) continue;
    l.slave = core::JointAngles{slave->pan_rad + centring(rng), slave->tilt_rad + centring(rng)};
    l.pixel += Eigen::Vector2d(pixel(rng), pixel(rng));
    l.enu_m += Eigen::Vector3d(survey(rng), survey(rng), survey(rng));
    out.push_back(l);
  }
  return out;
}

// `ptztrack-calib fit --landmark` argument of a sighting.
inline std::string landmark_arg(const LandmarkSighting& l) {
  char buf[256];
  std::snprintf(buf, sizeof buf, "%.4f,%.4f,%.4f@%.7f,%.7f@%.3f,%.3f", l.enu_m.x(), l.enu_m.y(),
                l.enu_m.z(), core::rad_to_deg(l.master.pan_rad),
                core::rad_to_deg(l.master.tilt_rad), l.pixel.x(), l.pixel.y());
  std::string arg = buf;
  if (l.slave) {
    std::snprintf(buf, sizeof buf, "@%.7f,%.7f", core::rad_to_deg(l.slave->pan_rad),
                  core::rad_to_deg(l.slave->tilt_rad));
    arg += buf;
  }
  return arg;
}

}  // namespace ptz::calibration::test_landmarks
