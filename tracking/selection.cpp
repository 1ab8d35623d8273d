#include "tracking/selection.hpp"

#include <limits>
#include <stdexcept>

namespace ptz::tracking {

namespace {
void require(bool ok, const char* what) {
  if (!ok) throw std::invalid_argument(what);
}
constexpr double kZoneEpsRad = 1e-4;  // avoids division by zero at the zone centre
}  // namespace

const char* to_string(SelectionRule rule) {
  switch (rule) {
    case SelectionRule::kFirstConfirmed: return "first_confirmed";
    case SelectionRule::kLargest: return "largest";
    case SelectionRule::kFastest: return "fastest";
    case SelectionRule::kClosestToZone: return "closest_to_zone";
  }
  return "unknown";
}

SelectionRule selection_rule_from_string(const std::string& name) {
  if (name == "first_confirmed") return SelectionRule::kFirstConfirmed;
  if (name == "largest") return SelectionRule::kLargest;
  if (name == "fastest") return SelectionRule::kFastest;
  if (name == "closest_to_zone") return SelectionRule::kClosestToZone;
  throw std::invalid_argument("selection rule '" + name +
                              "' is not one of first_confirmed, largest, fastest, closest_to_zone");
}

void SelectionOptions::check() const {
  require(hysteresis_ratio >= 1.0, "selection.hysteresis_ratio must be >= 1");
  require(hysteresis_frames >= 0, "selection.hysteresis_frames must be >= 0");
}

void RegionOptions::check() const {
  require(0.0 <= x_min && x_min < x_max && x_max <= 1.0, "region.x_min/x_max must satisfy 0<=min<max<=1");
  require(0.0 <= y_min && y_min < y_max && y_max <= 1.0, "region.y_min/y_max must satisfy 0<=min<max<=1");
  require(lead_time_s >= 0.0, "region.lead_time_s must be >= 0");
}

TargetSelector::TargetSelector(const SelectionOptions& options) : options_(options) {
  options_.check();
}

double TargetSelector::score(const Track& t) const {
  switch (options_.rule) {
    case SelectionRule::kFirstConfirmed:
      return -static_cast<double>(t.confirmed_at_ns);  // earlier is better
    case SelectionRule::kLargest:
      return t.angular_area_sr();
    case SelectionRule::kFastest: return t.filter.velocity_rad_s().norm();
    case SelectionRule::kClosestToZone: {
      const core::AzEl p = t.filter.position();
      const double d = core::angle_between(
          core::direction_from_az_el(p.azimuth_rad, p.elevation_rad),
          core::direction_from_az_el(options_.zone_centre.azimuth_rad,
                                     options_.zone_centre.elevation_rad));
      return 1.0 / (d + kZoneEpsRad);
    }
  }
  return 0.0;
}

std::optional<uint64_t> TargetSelector::update(const std::vector<Track>& tracks) {
  // Evidence of motion, ranked: travelled (8 of its sizes from its birth) over moved (2 sizes)
  // over none. A swaying bush or a flickering shadow edge is confirmed like a target and earns
  // "moved" at times, rarely "travelled".
  const auto motion_rank = [](const Track& t) { return t.has_travelled ? 2 : t.has_moved ? 1 : 0; };
  const Track* current = nullptr;
  const Track* best = nullptr;  // by the rule, among the confirmed tracks of the highest rank
  const Track* op = nullptr;
  for (const Track& t : tracks) {
    if (!t.confirmed()) continue;
    if (operator_id_ && t.id == *operator_id_) op = &t;
    if (selected_ && t.id == *selected_) current = &t;
    if (best == nullptr || motion_rank(t) > motion_rank(*best) ||
        (motion_rank(t) == motion_rank(*best) && score(t) > score(*best))) {
      best = &t;
    }
  }
  // A selection with less evidence of motion than the best gives way at once.
  if (current != nullptr && best != nullptr && motion_rank(*current) < motion_rank(*best)) {
    current = nullptr;
  }
  if (op != nullptr) {
    selected_ = op->id;
    challenger_.reset();
    return selected_;
  }
  if (best == nullptr) {
    selected_.reset();
    challenger_.reset();
    return selected_;
  }
  if (current == nullptr) {  // nothing selected, deleted, or beaten by a moved one: switch at once
    selected_ = best->id;
    challenger_.reset();
    return selected_;
  }
  // First-confirmed never switches while its track lives; the other rules switch only when a
  // challenger beats the current selection clearly for several frames.
  const bool beats =
      options_.rule != SelectionRule::kFirstConfirmed && best->id != current->id &&
      score(*best) > options_.hysteresis_ratio * score(*current);
  if (!beats) {
    challenger_.reset();
    challenger_frames_ = 0;
  } else {
    if (challenger_ != best->id) {
      challenger_ = best->id;
      challenger_frames_ = 0;
    }
    if (++challenger_frames_ >= options_.hysteresis_frames) {
      selected_ = best->id;
      challenger_.reset();
      challenger_frames_ = 0;
    }
  }
  return selected_;
}

MoveRequest check_region(const Track& track, const core::CameraModel& camera,
                         const Eigen::Matrix3d& world_from_camera, const RegionOptions& region) {
  MoveRequest r;
  const core::AzEl p = track.filter.position_at(region.lead_time_s);
  r.target_dir_in_world = core::direction_from_az_el(p.azimuth_rad, p.elevation_rad);
  const auto px = camera.project(world_from_camera.transpose() * r.target_dir_in_world);
  if (!px) {
    r.needed = true;
    return r;
  }
  r.target_px = *px;
  const double w = camera.width(), h = camera.height();
  r.target_in_image = px->x() >= -0.5 && px->y() >= -0.5 && px->x() <= w - 0.5 && px->y() <= h - 0.5;
  const double fx = (px->x() + 0.5) / w, fy = (px->y() + 0.5) / h;
  r.needed = fx < region.x_min || fx > region.x_max || fy < region.y_min || fy > region.y_max;
  return r;
}

}  // namespace ptz::tracking
