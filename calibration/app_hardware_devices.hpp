// ptztrack-calib's hardware back-end (executable only): the rig's real devices (Aravis cameras,
// CANopen/Modbus axes) from the daemon's TOML configuration via daemon::open_rig_hardware; the
// same back-end talks to ptztrack-sim's protocol servers (config/sim.toml).
#pragma once

#include <Eigen/Core>
#include <string>

#include "calibration/pairs_session.hpp"
#include "daemon/config.hpp"
#include "daemon/hardware.hpp"

namespace ptz::calibration {

struct HardwareNominalOptions {
  double master_focal_guess_px = 0.0;     // 0: needs --master-intrinsics
  std::string master_intrinsics;          // intrinsics.yaml of the master (optional)
  std::string slave_intrinsics;           // default: the config's calibration.slave_intrinsics
  Eigen::Vector3d slave_base_m{0, 0, 0};  // survey, master base frame (required)
  double master_height_above_ground_m = 0.0;
};

class HardwareRig {
 public:
  // Loads the configuration, opens, configures and activates every device; throws SessionError
  // naming the device that does not answer.
  HardwareRig(const std::string& config_file, const HardwareNominalOptions& options);
  ~HardwareRig();
  RigDevices devices();
  const RigNominal& nominal() const { return nominal_; }

 private:
  daemon::Config config_;
  daemon::RigHardware hw_;
  RigNominal nominal_;
};

}  // namespace ptz::calibration
