#include "daemon/range_gate.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace ptz::daemon {

void RangeGateOptions::check() const {
  if (!(gate_sigmas >= 0.0))
    throw std::invalid_argument("RangeGateOptions.gate_sigmas: must be >= 0");
  if (!(window_s > 0.0)) throw std::invalid_argument("RangeGateOptions.window_s: must be > 0");
  if (min_history < 1 || min_history > 32) {
    throw std::invalid_argument("RangeGateOptions.min_history: must be in [1, 32]");
  }
  if (!(max_radial_speed_m_s >= 0.0) || !std::isfinite(max_radial_speed_m_s)) {
    throw std::invalid_argument("RangeGateOptions.max_radial_speed_m_s: must be finite and >= 0");
  }
  if (max_consecutive_refusals < 1 || max_consecutive_refusals > 32) {
    throw std::invalid_argument("RangeGateOptions.max_consecutive_refusals: must be in [1, 32]");
  }
}

RangeGate::RangeGate(RangeGateOptions options) : options_(options) { options_.check(); }

namespace {

// Drops the entries of [0, size) older than the window before `time_ns`; they are in time order.
template <typename Entries>
void drop_older(Entries* entries, std::size_t* size, std::int64_t time_ns, std::int64_t window_ns) {
  std::size_t old = 0;
  while (old < *size && time_ns - (*entries)[old].time_ns > window_ns) ++old;
  if (old == 0) return;
  std::move(entries->begin() + static_cast<std::ptrdiff_t>(old),
            entries->begin() + static_cast<std::ptrdiff_t>(*size), entries->begin());
  *size -= old;
}

// Appends `e` to [0, size), the oldest going when the array is full.
template <typename Entries, typename Entry>
void push_newest(Entries* entries, std::size_t* size, const Entry& e) {
  if (*size == entries->size()) {
    std::move(entries->begin() + 1, entries->end(), entries->begin());
    --*size;
  }
  (*entries)[(*size)++] = e;
}

}  // namespace

void RangeGate::prepare(std::uint64_t track_id, std::int64_t time_ns) {
  if (track_id != track_id_) {
    track_id_ = track_id;
    size_ = 0;
    refusals_size_ = 0;
    have_last_ = false;
  }
  const auto window_ns = static_cast<std::int64_t>(options_.window_s * 1e9);
  drop_older(&history_, &size_, time_ns, window_ns);
  drop_older(&refusals_, &refusals_size_, time_ns, window_ns);
}

bool RangeGate::near_median(const Entry* entries, std::size_t n, const Entry& e) const {
  std::array<double, kCapacity> inverse{}, inverse_sigma{};
  for (std::size_t i = 0; i < n; ++i) {
    inverse[i] = entries[i].inverse_m;
    inverse_sigma[i] = entries[i].inverse_sigma;
  }
  const auto mid = static_cast<std::ptrdiff_t>(n / 2);
  const auto end = static_cast<std::ptrdiff_t>(n);
  std::nth_element(inverse.begin(), inverse.begin() + mid, inverse.begin() + end);
  std::nth_element(inverse_sigma.begin(), inverse_sigma.begin() + mid, inverse_sigma.begin() + end);
  const auto m = static_cast<std::size_t>(mid);
  return std::abs(e.inverse_m - inverse[m]) <=
         options_.gate_sigmas * std::hypot(e.inverse_sigma, inverse_sigma[m]);
}

bool RangeGate::reachable(const Entry& from, const Entry& e) const {
  const double age_s = std::max<std::int64_t>(0, e.time_ns - from.time_ns) * 1e-9;
  const double reach_m = options_.max_radial_speed_m_s * age_s;
  const double range_m = 1.0 / from.inverse_m;
  const double nearest_inverse =
      range_m > reach_m ? 1.0 / (range_m - reach_m) : std::numeric_limits<double>::infinity();
  const double farthest_inverse = 1.0 / (range_m + reach_m);
  const double margin = options_.gate_sigmas * std::hypot(e.inverse_sigma, from.inverse_sigma);
  return e.inverse_m >= farthest_inverse - margin && e.inverse_m <= nearest_inverse + margin;
}

RangeGate::Verdict RangeGate::judge(std::uint64_t track_id, std::int64_t time_ns, double range_m,
                                    double sigma_m) {
  if (!(options_.gate_sigmas > 0.0)) return Verdict::kAgrees;
  prepare(track_id, time_ns);
  if (!(range_m > 0.0) || !std::isfinite(range_m) || !std::isfinite(sigma_m)) {
    return Verdict::kAgrees;  // nothing to compare
  }
  const Entry e = Entry::of(time_ns, range_m, sigma_m);
  if (size_ >= static_cast<std::size_t>(options_.min_history)) {
    if (near_median(history_.data(), size_, e)) return Verdict::kAgrees;
  } else if (have_last_) {
    if (reachable(last_, e)) return Verdict::kAgrees;
  } else {
    return Verdict::kAgrees;  // the track's first range
  }
  if (refusals_size_ >= static_cast<std::size_t>(options_.max_consecutive_refusals) &&
      near_median(refusals_.data(), refusals_size_, e)) {
    return Verdict::kAgreesWithRefusals;
  }
  return Verdict::kRefused;
}

bool RangeGate::agrees(std::uint64_t track_id, std::int64_t time_ns, double range_m,
                       double sigma_m) {
  return judge(track_id, time_ns, range_m, sigma_m) != Verdict::kRefused;
}

bool RangeGate::accepts(std::uint64_t track_id, std::int64_t time_ns, double range_m,
                        double sigma_m) {
  switch (judge(track_id, time_ns, range_m, sigma_m)) {
    case Verdict::kAgrees:
      refusals_size_ = 0;
      return true;
    case Verdict::kAgreesWithRefusals:
      // The refusals were right: they are the history now.
      std::copy(refusals_.begin(), refusals_.begin() + static_cast<std::ptrdiff_t>(refusals_size_),
                history_.begin());
      size_ = refusals_size_;
      last_ = refusals_[refusals_size_ - 1];
      have_last_ = true;
      refusals_size_ = 0;
      return true;
    case Verdict::kRefused:
      break;
  }
  ++refused_;
  const Entry e = Entry::of(time_ns, range_m, sigma_m);
  // A refusal unlike the run before it starts a new run.
  if (refusals_size_ > 0 && !near_median(refusals_.data(), refusals_size_, e)) refusals_size_ = 0;
  push_newest(&refusals_, &refusals_size_, e);
  return false;
}

void RangeGate::remember(std::uint64_t track_id, std::int64_t time_ns, double range_m,
                         double sigma_m) {
  if (!(range_m > 0.0) || !std::isfinite(range_m) || !std::isfinite(sigma_m)) return;
  prepare(track_id, time_ns);
  last_ = Entry::of(time_ns, range_m, sigma_m);
  have_last_ = true;
  push_newest(&history_, &size_, last_);
}

}  // namespace ptz::daemon
