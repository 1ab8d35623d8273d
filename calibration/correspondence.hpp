// One master/slave correspondence recorded during a pointing calibration: the master sees a world
// point at a pixel, the slave is driven until the point is near its image centre, and both encoders
// and the residual offset in the slave image are saved.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "core/gimbal.hpp"

namespace ptz::calibration {

struct Correspondence {
  core::JointAngles master;            // master encoder angles
  Eigen::Vector2d master_pixel{0, 0};  // measured (distorted) master pixel of the point
  core::JointAngles slave;             // slave encoder angles when recording stopped
  // Measured offset of the point from the slave image centre when recording stopped, px
  // (+x right, +y down). The published method treats it as zero (it only guarantees <= 10 px).
  Eigen::Vector2d slave_offset_px{0, 0};
  double zoom = 0.0;     // slave zoom encoder at recording (normalised 0..1)
  double quality = 1.0;  // weight in (0, 1]; e.g. from the centroid's SNR
  // Correspondences with the same id (>= 0) see one world point: the same feature found again in
  // the master image of another grid node, paired with the same slave measurement. The RigModel
  // fit gives them one point and counts the slave measurement once. -1: a point of its own.
  int point_id = -1;
};

// How the recorded slave angles are turned into "where the slave should have pointed".
enum class OffsetUse {
  kIgnore,  // the published way: the slave angles as recorded (offset <= tolerance taken as 0)
  kFold,    // the residual offset is converted to angles and folded into the slave angles
};

// Slave encoder angles that would centre the point, given the slave's focal length in pixels
// (nominal kinematics; exact for an offset-free slave, error ~ offset x gimbal offsets otherwise).
core::JointAngles centred_slave_joints(const Correspondence& c, double slave_focal_px,
                                       OffsetUse use);

// Correspondences grouped by their master encoder angles (one group per master node, in the
// order the nodes first appear).
std::vector<std::vector<Correspondence>> group_by_master_node(
    const std::vector<Correspondence>& correspondences);

}  // namespace ptz::calibration
