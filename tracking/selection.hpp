// Target selection (operator's choice by id, else a configured rule, with hysteresis) and the
// master's keep-in-region check (reports when the master must move to keep the selected target
// inside a configured region of its image; the control module commands the move).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "core/angles.hpp"
#include "core/camera.hpp"
#include "tracking/tracker.hpp"

namespace ptz::tracking {

enum class SelectionRule { kFirstConfirmed, kLargest, kFastest, kClosestToZone };
const char* to_string(SelectionRule rule);
// "first_confirmed", "largest", "fastest", "closest_to_zone"; throws naming the value otherwise.
SelectionRule selection_rule_from_string(const std::string& name);

struct SelectionOptions {
  SelectionRule rule = SelectionRule::kFirstConfirmed;
  core::AzEl zone_centre;          // for kClosestToZone
  double hysteresis_ratio = 1.3;   // a challenger's score must exceed the current one by this
  int hysteresis_frames = 5;       // for this many consecutive frames
  void check() const;
};

class TargetSelector {
 public:
  explicit TargetSelector(const SelectionOptions& options);

  // The operator's choice wins while that track lives; nullopt returns to the rule.
  void set_operator_choice(std::optional<uint64_t> id) { operator_id_ = id; }
  // Picks among confirmed tracks, those with the most evidence of motion first (travelled, then
  // moved: Track::has_travelled, has_moved); returns the selected id (nullopt when none is
  // confirmed).
  std::optional<uint64_t> update(const std::vector<Track>& tracks);
  std::optional<uint64_t> selected() const { return selected_; }

 private:
  double score(const Track& t) const;  // larger is better
  SelectionOptions options_;
  std::optional<uint64_t> operator_id_;
  std::optional<uint64_t> selected_;
  std::optional<uint64_t> challenger_;
  int challenger_frames_ = 0;
};

// Region of the master image (fractions of width and height) the selected target should stay in.
struct RegionOptions {
  double x_min = 0.25, x_max = 0.75;
  double y_min = 0.25, y_max = 0.75;
  double lead_time_s = 0.0;  // check the position predicted this far ahead
  void check() const;
};

struct MoveRequest {
  bool needed = false;                   // the target is (or will be) outside the region
  bool target_in_image = false;
  Eigen::Vector2d target_px = Eigen::Vector2d::Zero();  // full-resolution pixel, when projectable
  Eigen::Vector3d target_dir_in_world = Eigen::Vector3d::UnitY();  // point the boresight here
};

// Where the track is (at lead_time_s ahead) in the master image at orientation world_from_camera,
// and whether the master must move.
MoveRequest check_region(const Track& track, const core::CameraModel& camera,
                         const Eigen::Matrix3d& world_from_camera, const RegionOptions& region);

}  // namespace ptz::tracking
