#include "tracking/tracker.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <stdexcept>

#include "tracking/hungarian.hpp"

namespace ptz::tracking {

namespace {
constexpr double kNsPerS = 1e9;
constexpr int kMaxConfirmWindow = 32;
constexpr double kMinCosElevation = 0.05;  // azimuth spread near the zenith, bounded
// Frames a duplicate coasts before it is dropped (a target merged into clutter for a frame or two
// keeps its track).
constexpr int kDuplicateMisses = 3;
constexpr double kRecentSizeTimeS = 2.0;  // decay time of Track::recent_width_rad / _height_rad
// Size changes up to this fraction of the recent size are the segmentation's jitter.
constexpr double kSizeJitter = 0.3;
void require(bool ok, const char* what) {
  if (!ok) throw std::invalid_argument(what);
}
}  // namespace

void TrackerOptions::check() const {
  require(accel_psd_rad2_s3 > 0.0, "tracker.accel_psd_rad2_s3 must be > 0");
  require(measurement_sigma_floor_rad > 0.0, "tracker.measurement_sigma_floor_rad must be > 0");
  require(initial_velocity_sigma_rad_s > 0.0, "tracker.initial_velocity_sigma_rad_s must be > 0");
  require(gate_chi2 > 0.0, "tracker.gate_chi2 must be > 0");
  require(confirm_window >= 1 && confirm_window <= kMaxConfirmWindow,
          "tracker.confirm_window must be in [1, 32]");
  require(confirm_hits >= 1 && confirm_hits <= confirm_window,
          "tracker.confirm_hits must be in [1, confirm_window]");
  require(tentative_max_misses >= 0, "tracker.tentative_max_misses must be >= 0");
  require(stationary_hold_s >= 0.0 && std::isfinite(stationary_hold_s),
          "tracker.stationary_hold_s must be finite and >= 0");
  require(keep_alive_in_view_s >= 0.0, "tracker.keep_alive_in_view_s must be >= 0");
  require(keep_alive_out_of_view_s >= 0.0, "tracker.keep_alive_out_of_view_s must be >= 0");
  require(max_position_sigma_rad > 0.0, "tracker.max_position_sigma_rad must be > 0");
  require(stitch_velocity_sigma_rad_s >= 0.0, "tracker.stitch_velocity_sigma_rad_s must be >= 0");
  require(stitch_memory_s >= 0.0 && std::isfinite(stitch_memory_s),
          "tracker.stitch_memory_s must be finite and >= 0");
}

bool MasterView::contains(const Eigen::Vector3d& dir_in_world) const {
  if (camera == nullptr) return true;
  const auto px = camera->project(world_from_camera.transpose() * dir_in_world);
  if (!px) return false;
  return (*px)(0) >= -0.5 && (*px)(1) >= -0.5 && (*px)(0) <= camera->width() - 0.5 &&
         (*px)(1) <= camera->height() - 0.5;
}

Tracker::Tracker(const TrackerOptions& options) : options_(options) { options_.check(); }

const Track* Tracker::find(uint64_t id) const {
  for (const Track& t : tracks_) {
    if (t.id == id) return &t;
  }
  return nullptr;
}

const std::vector<Track>& Tracker::update(int64_t time_ns, const std::vector<Detection>& dets,
                                          const MasterView* view) {
  deleted_.clear();
  const double dt = started_ ? static_cast<double>(time_ns - last_time_ns_) / kNsPerS : 0.0;
  started_ = true;
  last_time_ns_ = time_ns;

  for (Track& t : tracks_) {
    t.filter.predict(dt, options_.accel_psd_rad2_s3);
    t.filter_time_ns = time_ns;
    t.hit_history <<= 1;
    t.detection_index = -1;
  }
  for (Track& t : lost_) {
    t.filter.predict(dt, options_.accel_psd_rad2_s3);
    t.filter_time_ns = time_ns;
  }
  auto sigma_of = [&](const Detection& d) {
    return std::max(d.centroid_sigma_rad, options_.measurement_sigma_floor_rad);
  };

  // Gated costs and the optimal assignment.
  const int nt = static_cast<int>(tracks_.size()), nd = static_cast<int>(dets.size());
  cost_.assign(static_cast<size_t>(nt) * nd, kForbiddenCost);
  std::vector<char> det_in_some_gate(nd, 0);
  for (int i = 0; i < nt; ++i) {
    for (int j = 0; j < nd; ++j) {
      const double m2 = tracks_[i].filter.mahalanobis2(dets[j].az_el, sigma_of(dets[j]));
      if (m2 <= options_.gate_chi2) {
        cost_[static_cast<size_t>(i) * nd + j] = m2;
        det_in_some_gate[j] = 1;
      }
    }
  }
  const Assignment assignment = solve_assignment(cost_, nt, nd);

  for (int i = 0; i < nt; ++i) {
    Track& t = tracks_[i];
    const int j = assignment.col_of_row[i];
    if (j >= 0) {
      // A blob smaller than the target lately was (behind an occluder) or larger than last frame
      // (merged with clutter) has a biased centroid: its size change beyond the jitter is added
      // to the sigma, so the drift does not become the rate. Only for targets with a record of
      // motion: clutter's tracks stay as they were (docs/tracking.md, "Size changes").
      const double decay = std::exp(-dt / kRecentSizeTimeS);
      t.recent_width_rad = std::max(t.angular_width_rad, t.recent_width_rad * decay);
      t.recent_height_rad = std::max(t.angular_height_rad, t.recent_height_rad * decay);
      double size_sigma = 0.0;
      if (t.has_travelled) {
        const double w = dets[j].angular_width_rad, h = dets[j].angular_height_rad;
        const double change = std::max({t.recent_width_rad - w, t.recent_height_rad - h,
                                        w - t.angular_width_rad, h - t.angular_height_rad});
        const double jitter = kSizeJitter * std::max(t.recent_width_rad, t.recent_height_rad);
        size_sigma = std::max(0.0, change - jitter);
      }
      t.filter.update(dets[j].az_el, std::hypot(sigma_of(dets[j]), size_sigma));
      t.hit_history |= 1u;
      ++t.hits;
      t.consecutive_misses = 0;
      t.last_seen_ns = time_ns;
      t.detection_index = j;
      t.angular_width_rad = dets[j].angular_width_rad;
      t.angular_height_rad = dets[j].angular_height_rad;
      // Stationary since when: the anchor moves on once the target has left its own size.
      const double size = std::max(t.angular_width_rad, t.angular_height_rad);
      if (core::angle_between(dets[j].dir_in_world, t.hold_anchor_dir) > size) {
        t.hold_anchor_dir = dets[j].dir_in_world;
        t.hold_since_ns = time_ns;
      }
      t.max_size_rad = std::max(t.max_size_rad, size);
      const double from_birth = core::angle_between(dets[j].dir_in_world, t.birth_dir);
      t.has_moved = t.has_moved || from_birth > kMovedSizes * t.max_size_rad;
      t.has_travelled = t.has_travelled || from_birth > kTravelledSizes * t.max_size_rad;
    } else {
      ++t.consecutive_misses;
    }
    const core::AzEl p = t.filter.position();
    t.in_view = view == nullptr || view->contains(core::direction_from_az_el(p.azimuth_rad,
                                                                              p.elevation_rad));
    if (t.status == TrackStatus::kTentative) {
      const uint32_t window_mask = options_.confirm_window >= kMaxConfirmWindow
                                       ? 0xffffffffu
                                       : ((1u << options_.confirm_window) - 1u);
      if (std::popcount(t.hit_history & window_mask) >= options_.confirm_hits) {
        t.status = TrackStatus::kConfirmed;
        t.confirmed_at_ns = time_ns;
      }
    }
  }

  // Stitching (see tracker.hpp): tracks confirmed this frame continue coasting confirmed ones,
  // or lost ones.
  std::erase_if(lost_, [&](const Track& t) {
    return static_cast<double>(time_ns - t.last_seen_ns) / kNsPerS > options_.stitch_memory_s;
  });
  auto stitch_m2 = [&](const Track& old, const Track& fresh) {
    const double gap_s = static_cast<double>(time_ns - old.last_seen_ns) / kNsPerS;
    const double spread = options_.stitch_velocity_sigma_rad_s * gap_s;
    const double cos_el = std::max(std::cos(old.filter.position().elevation_rad), kMinCosElevation);
    Eigen::Matrix2d s = old.filter.covariance().topLeftCorner<2, 2>() +
                        fresh.filter.covariance().topLeftCorner<2, 2>();
    s(0, 0) += spread * spread / (cos_el * cos_el);
    s(1, 1) += spread * spread;
    const Eigen::Vector2d y = old.filter.innovation(fresh.filter.position());
    return y.dot(s.ldlt().solve(y));
  };
  std::vector<char> absorbed(tracks_.size(), 0);
  if (options_.stitch_velocity_sigma_rad_s > 0.0) {
    for (int i = 0; i < nt; ++i) {
      Track& fresh = tracks_[i];
      if (!fresh.confirmed() || fresh.confirmed_at_ns != time_ns || fresh.stitches > 0) continue;
      int best = -1, best_lost = -1;
      double best_m2 = options_.gate_chi2;
      for (int k = 0; k < nt; ++k) {
        const Track& old = tracks_[k];
        if (k == i || absorbed[k] || !old.confirmed() || old.confirmed_at_ns == time_ns ||
            old.last_seen_ns >= fresh.first_seen_ns) {
          continue;
        }
        if (const double m2 = stitch_m2(old, fresh); m2 < best_m2) {
          best_m2 = m2;
          best = k;
        }
      }
      for (int k = 0; k < static_cast<int>(lost_.size()); ++k) {
        if (lost_[k].last_seen_ns >= fresh.first_seen_ns) continue;
        if (const double m2 = stitch_m2(lost_[k], fresh); m2 < best_m2) {
          best_m2 = m2;
          best_lost = k;
          best = -1;
        }
      }
      if (best < 0 && best_lost < 0) continue;
      const Track& old = best >= 0 ? tracks_[best] : lost_[best_lost];
      fresh.id = old.id;
      fresh.first_seen_ns = old.first_seen_ns;
      fresh.confirmed_at_ns = old.confirmed_at_ns;
      fresh.hits += old.hits;
      fresh.stitches = old.stitches + 1;
      fresh.has_moved = fresh.has_moved || old.has_moved;
      fresh.has_travelled = fresh.has_travelled || old.has_travelled;
      if (best >= 0) {
        absorbed[best] = 1;
      } else {
        lost_.erase(lost_.begin() + best_lost);
      }
    }
  }

  // Duplicates: confirmed tracks coasting for kDuplicateMisses frames, inside the box of one seen
  // this frame.
  std::vector<char> duplicate(tracks_.size(), 0);
  if (options_.drop_coasting_duplicates) {
    for (size_t i = 0; i < tracks_.size(); ++i) {
      const Track& t = tracks_[i];
      if (absorbed[i] || !t.confirmed() || t.consecutive_misses < kDuplicateMisses) continue;
      const core::AzEl p = t.filter.position();
      for (size_t k = 0; k < tracks_.size() && !duplicate[i]; ++k) {
        const Track& seen = tracks_[k];
        if (k == i || absorbed[k] || !seen.confirmed() || seen.detection_index < 0) continue;
        // A target with a record of motion whose blob has merged with clutter is not the
        // duplicate of the clutter's track: it coasts on, to take its own blob back.
        if (t.has_travelled && !seen.has_travelled) continue;
        const core::AzEl q = seen.filter.position();
        const double dx = core::wrap_pi(p.azimuth_rad - q.azimuth_rad) *
                          std::max(std::cos(q.elevation_rad), kMinCosElevation);
        const double dy = p.elevation_rad - q.elevation_rad;
        duplicate[i] = std::abs(dx) <= 0.5 * seen.angular_width_rad &&
                       std::abs(dy) <= 0.5 * seen.angular_height_rad;
      }
    }
  }

  // Deletion.
  std::vector<Track> kept;
  kept.reserve(tracks_.size() + dets.size());
  for (size_t index = 0; index < tracks_.size(); ++index) {
    Track& t = tracks_[index];
    if (absorbed[index]) continue;  // lives on under its id in the track that continued it
    bool remove = false;
    if (t.status == TrackStatus::kTentative) {
      remove = t.consecutive_misses > options_.tentative_max_misses;
    } else {
      const double unseen_s = static_cast<double>(time_ns - t.last_seen_ns) / kNsPerS;
      const double keep = t.in_view ? options_.keep_alive_in_view_s
                                    : options_.keep_alive_out_of_view_s;
      remove = unseen_s > keep;
    }
    remove = remove || duplicate[index];
    const bool unseen = remove;
    if (t.filter.position_sigma_rad() > options_.max_position_sigma_rad) remove = true;
    if (remove) {
      if (t.confirmed()) deleted_.push_back(t.id);
      if (t.confirmed() && unseen && options_.stitch_memory_s > 0.0) lost_.push_back(std::move(t));
    } else {
      kept.push_back(std::move(t));
    }
  }
  tracks_ = std::move(kept);

  // Births from detections that no track claimed nor gated.
  for (int j = 0; j < nd; ++j) {
    if (assignment.row_of_col[j] >= 0 || det_in_some_gate[j]) continue;
    Track t;
    t.id = next_id_++;
    t.filter = AngularKalman(dets[j].az_el, sigma_of(dets[j]),
                             options_.initial_velocity_sigma_rad_s);
    t.first_seen_ns = t.last_seen_ns = t.filter_time_ns = time_ns;
    t.hits = 1;
    t.hit_history = 1u;
    t.detection_index = j;
    t.angular_width_rad = dets[j].angular_width_rad;
    t.angular_height_rad = dets[j].angular_height_rad;
    t.hold_anchor_dir = t.birth_dir = dets[j].dir_in_world;
    t.hold_since_ns = time_ns;
    t.max_size_rad = std::max(t.angular_width_rad, t.angular_height_rad);
    if (options_.confirm_hits <= 1) {
      t.status = TrackStatus::kConfirmed;
      t.confirmed_at_ns = time_ns;
    }
    tracks_.push_back(std::move(t));
  }
  return tracks_;
}

void Tracker::hold_regions(std::vector<HoldRegion>* out) const {
  out->clear();
  if (options_.stationary_hold_s <= 0.0) return;
  for (const Track& t : tracks_) {
    if (!t.confirmed() || !t.in_view || !t.has_moved) continue;
    if (static_cast<double>(last_time_ns_ - t.confirmed_at_ns) / kNsPerS < kHoldMinConfirmedS) {
      continue;
    }
    const double stationary_s = static_cast<double>(last_time_ns_ - t.hold_since_ns) / kNsPerS;
    if (stationary_s > options_.stationary_hold_s) continue;
    const core::AzEl p = t.filter.position();
    const double lead = t.filter.angular_speed_rad_s(p) * kHoldLeadS;
    HoldRegion r;
    r.dir_in_world = core::direction_from_az_el(p.azimuth_rad, p.elevation_rad);
    r.half_width_rad = 0.75 * t.angular_width_rad + lead;
    r.half_height_rad = 0.75 * t.angular_height_rad + lead;
    out->push_back(r);
  }
}

}  // namespace ptz::tracking
