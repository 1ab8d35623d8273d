#include "calibration/correspondence.hpp"

#include <algorithm>

#include "core/angles.hpp"
#include "core/pointing_map.hpp"

namespace ptz::calibration {

core::JointAngles centred_slave_joints(const Correspondence& c, double slave_focal_px,
                                       OffsetUse use) {
  if (use == OffsetUse::kIgnore || slave_focal_px <= 0.0) return c.slave;
  const Eigen::Vector3d dir_in_camera(c.slave_offset_px.x() / slave_focal_px,
                                      c.slave_offset_px.y() / slave_focal_px, 1.0);
  core::JointAngles j =
      core::nominal_joints(core::nominal_base_from_camera(c.slave) * dir_in_camera);
  // Stay on the recorded pan branch.
  j.pan_rad = c.slave.pan_rad + core::angle_diff(j.pan_rad, c.slave.pan_rad);
  return j;
}

std::vector<std::vector<Correspondence>> group_by_master_node(
    const std::vector<Correspondence>& correspondences) {
  std::vector<std::vector<Correspondence>> nodes;
  for (const auto& c : correspondences) {
    auto it = std::find_if(nodes.begin(), nodes.end(), [&](const auto& n) {
      return n.front().master.pan_rad == c.master.pan_rad &&
             n.front().master.tilt_rad == c.master.tilt_rad;
    });
    if (it == nodes.end()) {
      nodes.push_back({c});
    } else {
      it->push_back(c);
    }
  }
  return nodes;
}

}  // namespace ptz::calibration
