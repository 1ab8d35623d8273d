// Scores the daemon's TRACK output against the simulator's truth file (docs/simulator.md#truth-file)
// for runs through the real protocols: the end-to-end test, the demo's summary and the pipeline
// benchmark's real-time mode. TRACK lines carry `mono_ns`, the slave exposure mid-point in
// CLOCK_MONOTONIC, which is the truth file's `exposure_mid_ns` of the same slave frame (the
// simulator and the daemon share the host's monotonic clock).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/camera.hpp"

namespace ptz::daemon {

struct TruthTarget {
  std::string name;
  Eigen::Vector3d position_m = Eigen::Vector3d::Zero();
  bool in_front = false, in_image = false;
  Eigen::Vector2d centre_px = Eigen::Vector2d::Zero();
  bool has_centre = false;  // the truth file gives centre_px only for targets in front
};

struct TruthFrame {
  std::string camera;
  std::int64_t exposure_mid_ns = 0;
  Eigen::Vector3d master_camera_m = Eigen::Vector3d::Zero();
  std::vector<TruthTarget> targets;
};

// Pointing errors are measured from core::picture_centre_px, where the daemon puts the followed
// target in the slave image. Inside the middle half of the picture on both axes (the "central
// quarter" of its area):
inline bool in_central_quarter(const Eigen::Vector2d& px, int width, int height) {
  const Eigen::Vector2d d = (px - core::picture_centre_px(width, height)).cwiseAbs();
  return d.x() <= 0.25 * width && d.y() <= 0.25 * height;
}
// A target's distance from the picture's centre when it is `seen` at centre_px; infinite when not
// (behind the slave camera). Both scorers (this one and virtual_run) count a frame by it.
inline double pointing_error_px(const Eigen::Vector2d& centre_px, bool seen, int width,
                                int height) {
  return seen ? (centre_px - core::picture_centre_px(width, height)).norm()
              : std::numeric_limits<double>::infinity();
}

// One TRACK line scored against the truth of its slave frame.
struct ScoredTrack {
  std::int64_t mono_ns = 0;
  bool matched = false;            // a truth target lies within the gate of the TRACK direction
  std::string target;
  bool has_range = false;
  double range_m = 0.0, range_sigma_m = 0.0, true_range_m = 0.0;
  bool in_central_quarter = false;
  double pointing_error_px = 0.0;
};

struct TruthScore {
  double target_first_in_master_s = -1.0;  // seconds from the first truth frame
  double acquired_s = -1.0;                // first TRACK with its target in the slave's centre quarter
  int slave_frames_after_acquisition = 0;  // every slave truth frame after acquisition
  int in_central_quarter = 0;              // of those, with the followed target in the centre quarter
  int range_samples = 0, range_within_2sigma = 0;
  double pointing_error_p50_px = -1.0, pointing_error_p95_px = -1.0;
  double time_to_acquire_s() const {
    return acquired_s < 0 || target_first_in_master_s < 0 ? -1.0
                                                           : acquired_s - target_first_in_master_s;
  }
  double central_fraction() const {
    return slave_frames_after_acquisition > 0
               ? double(in_central_quarter) / slave_frames_after_acquisition
               : 0.0;
  }
  double range_fraction() const {
    return range_samples > 0 ? double(range_within_2sigma) / range_samples : 0.0;
  }
};

class TruthIndex {
 public:
  // Reads a truth file; lines that do not parse (a file still being written) are skipped and
  // counted. Throws std::runtime_error when the file cannot be opened.
  explicit TruthIndex(const std::string& path, int slave_width, int slave_height);
  // Re-reads lines appended since the last call (live use while the simulator runs).
  void refresh();
  // Scores one TRACK object (the daemon's JSON); nullopt when its slave frame is not in the truth.
  std::optional<ScoredTrack> score(const nlohmann::json& track) const;
  // Scores a whole run: TRACK lines in order.
  TruthScore score_run(const std::vector<nlohmann::json>& tracks) const;
  size_t skipped_lines() const { return skipped_; }
  // Exposure time of the newest slave frame read so far (-1: none).
  std::int64_t latest_slave_ns() const {
    return slave_frames_.empty() ? -1 : slave_frames_.rbegin()->first;
  }

 private:
  void parse_line(const std::string& line);
  std::string path_;
  std::streamoff offset_ = 0;
  int width_, height_;
  std::map<std::int64_t, TruthFrame> slave_frames_;  // by exposure_mid_ns
  std::int64_t first_frame_ns_ = -1, first_master_target_ns_ = -1;
  size_t skipped_ = 0;
};

}  // namespace ptz::daemon
