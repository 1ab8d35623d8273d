// One servo axis (pan, tilt, zoom or focus), whatever its protocol (CANopen CiA 402, Modbus) or
// backend (production protocol client, simulator in-process model).
#pragma once

#include <optional>
#include <string>

#include "drivers/lifecycle.hpp"

namespace ptz::drivers {

// Drive state as the rig cares about it (CiA 402 states map onto it; Modbus drives report a subset).
enum class DriveState {
  kUnknown,
  kDisabled,     // not ready / switched off
  kEnabled,      // operation enabled, following set-points
  kHoming,
  kQuickStop,    // stopping or stopped by quick stop (e.g. heartbeat loss)
  kFault,
};
const char* to_string(DriveState state);

enum class AxisMode {
  kProfilePosition,          // point-to-point slews, parking (drive plans the trajectory)
  kCyclicSynchronousPosition,  // tracking: a new set-point every SYNC period
  kHoming,
};

// A position/velocity sample with the time it was measured (encoder latch), not received.
struct AxisState {
  double position_rad = 0.0;  // joint angle (zoom/focus: encoder units scaled to the configured unit)
  double velocity_rad_s = 0.0;
  TimeNs measured_at_ns = 0;
  DriveState drive_state = DriveState::kUnknown;
  std::uint32_t error_code = 0;  // protocol-specific (CiA 402 error code, Modbus alarm), 0 if none
  std::string error_text;        // decoded, empty if none
  // In fault because it lost its master (CiA 301 communication errors 0x81xx, e.g. the master
  // heartbeat): the controller was late, the gimbal is sound, and a fault reset clears it.
  bool communication_fault = false;
};

struct AxisLimits {
  double min_rad = -1e9, max_rad = 1e9;  // soft limits; the axis refuses set-points outside
  double max_velocity_rad_s = 1.0;
  double max_acceleration_rad_s2 = 1.0;
};

class Axis {
 public:
  virtual ~Axis() = default;
  virtual const std::string& name() const = 0;

  // Lifecycle. configure(): connect, boot, read back configuration. Throws std::runtime_error with
  // the device name and reason on failure (configuration time, not the cycle).
  virtual void configure() = 0;
  virtual void activate() = 0;    // enable the drive (CiA 402 to Operation enabled)
  virtual void deactivate() = 0;  // disable the drive; safe to call in any state

  // Cyclic. Never throw; bounded time.
  virtual CycleResult read(AxisState* state) = 0;
  // Position set-point for the current mode. Rejected (kError) outside the soft limits.
  virtual CycleResult write_position(double position_rad) = 0;

  virtual CycleResult set_mode(AxisMode mode) = 0;
  virtual CycleResult home() = 0;
  virtual CycleResult quick_stop() = 0;
  virtual CycleResult fault_reset() = 0;
  virtual const AxisLimits& limits() const = 0;
};

}  // namespace ptz::drivers
