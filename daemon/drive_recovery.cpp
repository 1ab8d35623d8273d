#include "daemon/drive_recovery.hpp"

#include <stdexcept>

namespace ptz::daemon {

bool drive_fault_clearable(std::span<const drivers::AxisState> states, std::span<const bool> lost) {
  bool any_fault = false;
  for (size_t i = 0; i < states.size(); ++i) {
    if (i < lost.size() && lost[i]) {
      any_fault = true;
      continue;
    }
    const drivers::AxisState& s = states[i];
    if (s.drive_state == drivers::DriveState::kQuickStop) return false;
    if (s.drive_state == drivers::DriveState::kFault) {
      if (!s.communication_fault) return false;
      any_fault = true;
    }
  }
  return any_fault;
}

RecoveryBudget::RecoveryBudget(int max_per_window, std::int64_t window_ns)
    : max_per_window_(max_per_window), window_ns_(window_ns) {
  if (max_per_window < 0)
    throw std::invalid_argument("RecoveryBudget: max_per_window must be >= 0");
  if (window_ns <= 0) throw std::invalid_argument("RecoveryBudget: window_ns must be > 0");
}

bool RecoveryBudget::take(std::int64_t now_ns) {
  while (!recent_ns_.empty() && recent_ns_.front() <= now_ns - window_ns_) recent_ns_.pop_front();
  if (static_cast<int>(recent_ns_.size()) >= max_per_window_) return false;
  recent_ns_.push_back(now_ns);
  ++taken_;
  return true;
}

}  // namespace ptz::daemon
