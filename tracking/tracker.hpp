// Multi-target tracker in world azimuth/elevation. Because the state is in world angles (from the
// master pose at exposure and the lens model), a master move does not disturb the tracks: ids stay
// stable across moves.
//
// Each frame: predict every track to the frame time, gate detection-track pairs by the squared
// Mahalanobis distance of the innovation, solve the assignment with the Hungarian algorithm, update
// assigned tracks, start tentative tracks from unassigned detections (not inside an existing
// track's gate), confirm a tentative track after `confirm_hits` hits in its last `confirm_window`
// frames, and delete: tentative tracks after `tentative_max_misses` consecutive misses, confirmed
// tracks when unseen for longer than the keep-alive time (one value while the prediction lies
// inside the master image, a longer one while it is out of view), or when their position
// uncertainty exceeds max_position_sigma_rad.
//
// Stitching: a target that passes behind an occluder (a tree, a building corner) shrinks, vanishes
// and re-emerges further on, often outside its coasting track's gate, and a new track starts. When
// that new track is confirmed, it takes the id of the confirmed track that has coasted since before
// the new one was born and whose prediction it matches best (Mahalanobis distance within
// gate_chi2, the prediction's uncertainty widened by stitch_velocity_sigma_rad_s times the gap, for
// the velocity error a shrinking blob leaves). The older track then ends without being reported
// deleted: the target keeps one id through the occlusion. An occlusion can outlast the keep-alive
// time: a confirmed track deleted for being unseen stays a stitch candidate (never reported, never
// assigned a detection) until stitch_memory_s after it was last seen, so a target that re-emerges
// later still takes its old id, and with it whether it has moved (the hold of a target that stops
// right after it re-emerges depends on that).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <vector>

#include "core/camera.hpp"
#include "tracking/detector.hpp"
#include "tracking/kalman.hpp"

namespace ptz::tracking {

struct TrackerOptions {
  double accel_psd_rad2_s3 = 1e-4;      // white acceleration spectral density per axis
  double measurement_sigma_floor_rad = 2e-4;
  double initial_velocity_sigma_rad_s = 0.1;
  double gate_chi2 = 16.0;              // 2 dof; 16 keeps ~99.97 % of true pairs
  int confirm_hits = 3;
  int confirm_window = 4;
  int tentative_max_misses = 1;
  double keep_alive_in_view_s = 1.0;
  double keep_alive_out_of_view_s = 3.0;
  double max_position_sigma_rad = 0.05;
  // Velocity uncertainty added to a coasting track's prediction when matching a new track to it
  // (see stitching above); 0 disables stitching. 0.05 rad/s: half a car's rate at 150 m.
  double stitch_velocity_sigma_rad_s = 0.05;
  // How long after it was last seen a deleted confirmed track can still be continued by a new one
  // (see stitching above). 3 s: a car behind a roadside tree or a house corner.
  double stitch_memory_s = 3.0;
  // A confirmed track that has missed 3 frames in a row while its position lies inside the box
  // of a confirmed track seen this frame is a duplicate of that target (two tracks on one faint,
  // fragmenting target, which took turns at its one blob): deleted then, into the lost tracks'
  // memory (a target hidden behind another comes back under its id), instead of coasting as a
  // false track for keep_alive_in_view_s. Not a track that has travelled (Track::has_travelled)
  // inside the box of one that has not: that is a target whose blob merged with clutter's.
  bool drop_coasting_duplicates = true;
  // Holding (hold_regions()): a confirmed track's surroundings are kept out of the background
  // model's learning once it has moved, so that a target that stops stays foreground and
  // tracked, until it has stayed within its own size for this long; then it is learnt like any
  // parked object. 0 disables holding.
  double stationary_hold_s = 60.0;
  void check() const;  // throws std::invalid_argument naming the field
};

enum class TrackStatus { kTentative, kConfirmed };

struct Track {
  uint64_t id = 0;
  TrackStatus status = TrackStatus::kTentative;
  AngularKalman filter;
  int64_t first_seen_ns = 0;
  int64_t last_seen_ns = 0;
  // The time `filter` is predicted to: the tracker's latest frame, later than last_seen_ns while
  // the track coasts. Extrapolate from this, never from last_seen_ns.
  int64_t filter_time_ns = 0;
  int64_t confirmed_at_ns = 0;
  int hits = 0;
  int consecutive_misses = 0;
  uint32_t hit_history = 0;      // bit i: hit i frames ago
  bool in_view = true;           // predicted inside the master image at the last frame
  int detection_index = -1;      // index into this frame's detections, -1 when missed
  double angular_width_rad = 0.0, angular_height_rad = 0.0;  // of the last detection
  // The detection box's extent over the last seconds (a maximum that decays with
  // kRecentSizeTimeS at each hit, held while the track coasts): what a blob shrinking behind an
  // occluder, or emerging from behind it, is measured against.
  double recent_width_rad = 0.0, recent_height_rad = 0.0;
  // Where the track has stayed within its own size since hold_since_ns (see stationary_hold_s).
  Eigen::Vector3d hold_anchor_dir = Eigen::Vector3d::Zero();
  int64_t hold_since_ns = 0;
  // Whether it has gone kMovedSizes of its largest size from where it was born: a target that
  // moves. A ghost (the background a parked target left) only wobbles as it separates from the
  // target and erodes.
  Eigen::Vector3d birth_dir = Eigen::Vector3d::Zero();
  double max_size_rad = 0.0;
  bool has_moved = false;
  // Whether it has gone kTravelledSizes of its largest size from where it was born: a target
  // with a record of motion (a swaying bush or a flickering shadow edge earns has_moved at
  // times, rarely this). Carried through stitches.
  bool has_travelled = false;
  int stitches = 0;              // occlusions this id was carried through (see stitching above)
  bool confirmed() const { return status == TrackStatus::kConfirmed; }
  double angular_area_sr() const { return angular_width_rad * angular_height_rad; }
};

// What the tracker needs to know about the master's view (to tell "left the image" from "missed").
struct MasterView {
  const core::CameraModel* camera = nullptr;  // full-resolution model
  Eigen::Matrix3d world_from_camera = Eigen::Matrix3d::Identity();
  bool contains(const Eigen::Vector3d& dir_in_world) const;
};

class Tracker {
 public:
  explicit Tracker(const TrackerOptions& options);

  // Advances to `time_ns` with this frame's detections. `view` may be null (then every track counts
  // as in view). Returns all live tracks (tentative and confirmed), oldest first.
  const std::vector<Track>& update(int64_t time_ns, const std::vector<Detection>& detections,
                                   const MasterView* view);
  const std::vector<Track>& tracks() const { return tracks_; }
  const Track* find(uint64_t id) const;
  // Ids of confirmed tracks deleted in the last update. A deleted id comes back if a new track
  // continues it within stitch_memory_s (see stitching above).
  const std::vector<uint64_t>& deleted_last_update() const { return deleted_; }
  // The regions the background model should not learn in the next frame (Detector::hold()):
  // every track in view confirmed for at least kHoldMinConfirmedS (a young one may be clutter)
  // that has moved (has_moved: a ghost, the background a target left, never moves and must be
  // learnt away) and whose hold has not run out: centred on its position, 1.5 times its last
  // detection's angular size plus the distance it moves in kHoldLeadS each side. Written into
  // *out (cleared first).
  void hold_regions(std::vector<HoldRegion>* out) const;
  static constexpr double kHoldLeadS = 0.1;
  static constexpr double kMovedSizes = 2.0;
  static constexpr double kTravelledSizes = 8.0;
  static constexpr double kHoldMinConfirmedS = 1.0;

 private:
  TrackerOptions options_;
  std::vector<Track> tracks_;
  std::vector<Track> lost_;  // deleted confirmed tracks kept for stitching, oldest first
  std::vector<uint64_t> deleted_;
  uint64_t next_id_ = 1;
  int64_t last_time_ns_ = 0;
  bool started_ = false;
  std::vector<double> cost_;
};

}  // namespace ptz::tracking
