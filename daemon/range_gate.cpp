#include "daemon/range_gate.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace ptz::daemon {

void RangeGateOptions::check() const {
  if (!(gate_sigmas >= 0.0))
    throw std::invalid_argument("RangeGateOptions.gate_sigmas: must be >= 0");
  if (!(window_s > 0.0)) throw std::invalid_argument("RangeGateOptions.window_s: must be > 0");
  if (min_history < 1 || min_history > 32) {
    throw std::invalid_argument("RangeGateOptions.min_history: must be in [1, 32]");
  }
  if (max_consecutive_refusals < 1) {
    throw std::invalid_argument("RangeGateOptions.max_consecutive_refusals: must be >= 1");
  }
}

RangeGate::RangeGate(RangeGateOptions options) : options_(options) { options_.check(); }

void RangeGate::prepare(std::uint64_t track_id, std::int64_t time_ns) {
  if (track_id != track_id_) {
    track_id_ = track_id;
    size_ = 0;
    consecutive_refusals_ = 0;
  }
  const auto window_ns = static_cast<std::int64_t>(options_.window_s * 1e9);
  std::size_t old = 0;
  while (old < size_ && time_ns - history_[old].time_ns > window_ns) ++old;
  if (old > 0) {
    std::move(history_.begin() + static_cast<std::ptrdiff_t>(old),
              history_.begin() + static_cast<std::ptrdiff_t>(size_), history_.begin());
    size_ -= old;
  }
}

bool RangeGate::agrees(std::uint64_t track_id, std::int64_t time_ns, double range_m,
                       double sigma_m) {
  if (!(options_.gate_sigmas > 0.0)) return true;
  prepare(track_id, time_ns);
  if (size_ < static_cast<std::size_t>(options_.min_history)) return true;
  if (!(range_m > 0.0) || !std::isfinite(sigma_m)) return true;  // nothing to compare
  std::array<double, kCapacity> inverse{}, inverse_sigma{};
  for (std::size_t i = 0; i < size_; ++i) {
    inverse[i] = history_[i].inverse_m;
    inverse_sigma[i] = history_[i].inverse_sigma;
  }
  const auto mid = static_cast<std::ptrdiff_t>(size_ / 2);
  std::nth_element(inverse.begin(), inverse.begin() + mid,
                   inverse.begin() + static_cast<std::ptrdiff_t>(size_));
  std::nth_element(inverse_sigma.begin(), inverse_sigma.begin() + mid,
                   inverse_sigma.begin() + static_cast<std::ptrdiff_t>(size_));
  const double new_inverse = 1.0 / range_m, new_sigma = sigma_m / (range_m * range_m);
  return std::abs(new_inverse - inverse[static_cast<std::size_t>(mid)]) <=
         options_.gate_sigmas * std::hypot(new_sigma, inverse_sigma[static_cast<std::size_t>(mid)]);
}

bool RangeGate::accepts(std::uint64_t track_id, std::int64_t time_ns, double range_m,
                        double sigma_m) {
  if (agrees(track_id, time_ns, range_m, sigma_m)) {
    consecutive_refusals_ = 0;
    return true;
  }
  ++refused_;
  if (++consecutive_refusals_ >= options_.max_consecutive_refusals) {
    size_ = 0;  // start again from the next range
    consecutive_refusals_ = 0;
  }
  return false;
}

void RangeGate::remember(std::uint64_t track_id, std::int64_t time_ns, double range_m,
                         double sigma_m) {
  if (!(range_m > 0.0) || !std::isfinite(range_m) || !std::isfinite(sigma_m)) return;
  prepare(track_id, time_ns);
  if (size_ == kCapacity) {
    std::move(history_.begin() + 1, history_.end(), history_.begin());
    --size_;
  }
  history_[size_++] = {time_ns, 1.0 / range_m, sigma_m / (range_m * range_m)};
}

}  // namespace ptz::daemon
