// ptztrack-calib's hardware back-end (executable only): the rig's real devices (Aravis cameras,
// CANopen/Modbus axes) from the daemon's TOML configuration via daemon::open_rig_hardware; the
// same back-end talks to ptztrack-sim's protocol servers (config/sim.toml).
#pragma once

#include <Eigen/Core>
#include <optional>
#include <string>

#include "calibration/pairs_session.hpp"
#include "daemon/config.hpp"
#include "daemon/hardware.hpp"

namespace ptz::calibration {

struct HardwareNominalOptions {
  double master_focal_guess_px = 0.0;  // 0: needs --master-intrinsics
  std::string master_intrinsics;       // intrinsics.yaml of the master (optional)
  std::string slave_intrinsics;        // default: the config's calibration.slave_intrinsics
  // Survey of the slave gimbal in the master base frame and the master's height above the ground;
  // unset: the configuration's calibration.slave_base_survey_m / master_height_above_ground_m
  // (the survey is required from one of them; the height defaults to 0, unknown).
  std::optional<Eigen::Vector3d> slave_base_m;
  std::optional<double> master_height_above_ground_m;
};

class HardwareRig {
 public:
  // Loads the configuration, opens, configures and activates every device; throws SessionError
  // naming the device that does not answer. The CANopen bus and the Modbus polls run at 50 Hz
  // (at most the configuration's control rate), and the bus's cycle thread (SYNC, the master
  // heartbeat the drives watch: 50 ms) and the camera stream threads ask for SCHED_FIFO
  // `realtime_priority` as in ptztrackd (0: none; refused quietly without the privilege): image
  // processing on a loaded machine must not starve them.
  HardwareRig(const std::string& config_file, const HardwareNominalOptions& options,
              int realtime_priority = kDefaultRealtimePriority);
  static constexpr int kDefaultRealtimePriority = 20;  // ptztrackd's default (--rt-priority)
  ~HardwareRig();
  RigDevices devices();
  const RigNominal& nominal() const { return nominal_; }

 private:
  daemon::Config config_;
  daemon::RigHardware hw_;
  RigNominal nominal_;
};

}  // namespace ptz::calibration
