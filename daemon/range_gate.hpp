// Consistency of the selected target's ranges over time. A new range far from the track's recent
// ones is refused: a cross-view match on the wrong part of the scene along the epipolar line
// passes the epipolar test with a confident, wrong range (measured on the default scenario: ranges
// 35-50 % short at a 1-2 m sigma). Compared in inverse range, where a triangulation's error is
// Gaussian (it is the parallax), against the median of the recent ones; with too few recent ones,
// against the last range used, widened by how far the target can have moved since.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

namespace ptz::daemon {

struct RangeGateOptions {
  // Refused beyond this many sigmas (of the new range and the median one combined); 0: off.
  double gate_sigmas = 4.0;
  double window_s = 0.5;  // the recent ranges: at most this much older than the new one
  int min_history = 5;    // recent ranges needed for the median
  // With fewer recent ranges, the last range used is the reference: the new one must lie within
  // the ranges the target can reach from it at this radial speed (then the gate's sigmas).
  double max_radial_speed_m_s = 50.0;
  // This many refusals in a row that agree with each other replace the history (the target's range
  // moved on, or the history was the wrong one): the next range agreeing with them is accepted.
  int max_consecutive_refusals = 3;
  void check() const;  // throws std::invalid_argument naming the field
};

class RangeGate {
 public:
  explicit RangeGate(RangeGateOptions options = {});

  // Whether a range of track `track_id` exposed at `time_ns` agrees with the track's recent
  // ranges, or with the last one used (always for a track with none), or with a full run of
  // refusals. Counts nothing, remembers nothing: for a provisional pairing, whose exposure is
  // asked again at its final one.
  bool agrees(std::uint64_t track_id, std::int64_t time_ns, double range_m, double sigma_m);
  // agrees(), and a refusal is counted and kept (a final pairing); a range agreeing only with the
  // run of refusals makes them the history. Remembers nothing.
  bool accepts(std::uint64_t track_id, std::int64_t time_ns, double range_m, double sigma_m);
  // Remembers a range that was used (a final pairing; the oldest goes when the history is full).
  void remember(std::uint64_t track_id, std::int64_t time_ns, double range_m, double sigma_m);
  std::uint64_t refused() const { return refused_; }

 private:
  struct Entry {
    std::int64_t time_ns = 0;
    double inverse_m = 0.0, inverse_sigma = 0.0;  // 1/m
    static Entry of(std::int64_t time_ns, double range_m, double sigma_m) {
      return {time_ns, 1.0 / range_m, sigma_m / (range_m * range_m)};
    }
  };
  enum class Verdict { kAgrees, kAgreesWithRefusals, kRefused };
  static constexpr std::size_t kCapacity = 32;  // > window_s x 30 fps
  // Switches to `track_id` (a new track starts empty) and drops entries older than the window.
  void prepare(std::uint64_t track_id, std::int64_t time_ns);
  Verdict judge(std::uint64_t track_id, std::int64_t time_ns, double range_m, double sigma_m);
  // Whether `e` lies within the gate of the median of entries[0, n).
  bool near_median(const Entry* entries, std::size_t n, const Entry& e) const;
  // Whether `e` lies within the ranges reachable from `from` in the time between them.
  bool reachable(const Entry& from, const Entry& e) const;

  RangeGateOptions options_;
  std::array<Entry, kCapacity> history_{};  // time order, history_[0] the oldest
  std::size_t size_ = 0;
  bool have_last_ = false;
  Entry last_{};  // the newest range remembered for this track, kept past the window
  std::array<Entry, kCapacity> refusals_{};  // the current run of refusals that agree, oldest first
  std::size_t refusals_size_ = 0;
  std::uint64_t track_id_ = 0;
  std::uint64_t refused_ = 0;
};

}  // namespace ptz::daemon
