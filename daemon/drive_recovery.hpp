// Which drive faults the daemon clears by itself, and how often. A drive that stopped because it
// lost the daemon (CiA 301 communication error, e.g. the master heartbeat missed for longer than
// the drive's consumer time while the host stalled), or a drive the daemon lost (silent, not
// answering), says the link or the host was in trouble, not the gimbal: the daemon waits for a
// lost drive to come back, resets it and tracks on, at most `max_per_window` times per window, so a
// host that keeps stalling still ends with the rig stopped for the operator. Any other fault
// (following error, limit switch, over-current, ...) is the operator's to clear (docs/daemon.md).
#pragma once

#include <cstdint>
#include <deque>
#include <span>

#include "drivers/axis.hpp"

namespace ptz::daemon {

// True when at least one axis is lost or in fault, every axis in fault is in fault for a
// communication error (AxisState::communication_fault), and no axis that is not lost is in a quick
// stop nobody asked for. `lost[i]`: axis i's read() gave it up (CycleStatus::kDeactivate: no
// heartbeat or no replies, or the drive left operation); its state is then stale and not looked at.
// A lost drive is a link's or a drive's trouble that can end (a cable, a drive restarting): the
// daemon waits for it to come back. Axes past the end of `lost` are not lost.
bool drive_fault_clearable(std::span<const drivers::AxisState> states,
                           std::span<const bool> lost = {});

class RecoveryBudget {
 public:
  // At most `max_per_window` recoveries in any `window_ns` (0: none ever).
  RecoveryBudget(int max_per_window, std::int64_t window_ns);

  // True, and counted, when fewer than max_per_window recoveries began in (now - window, now].
  bool take(std::int64_t now_ns);
  std::uint64_t taken() const { return taken_; }

 private:
  int max_per_window_;
  std::int64_t window_ns_;
  std::deque<std::int64_t> recent_ns_;  // start times of the recoveries still in the window
  std::uint64_t taken_ = 0;
};

}  // namespace ptz::daemon
