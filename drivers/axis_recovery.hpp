// Bringing a stopped axis (fault or quick stop) back to following set-points: the step the
// daemon's drive recovery and the calibration session's share. Header only: the calibration
// module talks to drivers:: interfaces without linking the protocol backends.
#pragma once

#include <stdexcept>

#include "drivers/axis.hpp"

namespace ptz::drivers {

// A fault reset if the axis reads as in fault, then enable and `mode`. Throws std::runtime_error
// "<axis>: <step>: <reason>" (activate()'s own errors name the axis already).
inline void reenable_axis(Axis& axis, AxisMode mode) {
  auto must = [&](const char* step, const CycleResult& r) {
    if (!r.is_ok()) throw std::runtime_error(axis.name() + ": " + step + ": " + r.error);
  };
  AxisState state;
  (void)axis.read(&state);
  if (state.drive_state == DriveState::kFault) must("fault reset", axis.fault_reset());
  axis.activate();
  must("mode", axis.set_mode(mode));
}

}  // namespace ptz::drivers
