// Tracker, selection and region logic on synthetic detections (no images).
#include "tracking/tracker.hpp"

#include <gtest/gtest.h>

#include <limits>
#include <optional>

#include "core/camera.hpp"
#include "core/gimbal.hpp"
#include "tracking/selection.hpp"

namespace ptz::tracking {
namespace {

constexpr int64_t kFrameNs = 40'000'000;  // 25 fps
constexpr double kFocalPx = 1000.0;

core::BrownConradyCamera make_camera() {
  core::Pinhole p;
  p.fx = p.fy = kFocalPx;
  p.cx = 639.5;
  p.cy = 399.5;
  return core::BrownConradyCamera(1280, 800, p, core::BrownConrady{});
}

Eigen::Matrix3d camera_at(double pan, double tilt) {
  return core::GimbalKinematics().world_from_camera({pan, tilt}).linear();
}

Detection detection_at(double az, double el, int64_t t_ns, double size_rad = 0.01) {
  Detection d;
  d.time_ns = t_ns;
  d.az_el = {az, el};
  d.dir_in_world = core::direction_from_az_el(az, el);
  d.angular_width_rad = d.angular_height_rad = size_rad;
  d.centroid_sigma_rad = 0.5 / kFocalPx;
  return d;
}

TEST(Tracker, ConfirmsAfterHitsAndDropsClutter) {
  Tracker tracker(TrackerOptions{});
  for (int k = 0; k < 6; ++k) {
    std::vector<Detection> dets = {detection_at(0.01 * k * 0.04, 0.0, k * kFrameNs)};
    if (k == 1) dets.push_back(detection_at(0.3, 0.1, k * kFrameNs));  // one-off clutter
    tracker.update(k * kFrameNs, dets, nullptr);
    if (k == 1) {
      EXPECT_FALSE(tracker.tracks().front().confirmed());
    }
  }
  ASSERT_EQ(tracker.tracks().size(), 1u);
  EXPECT_TRUE(tracker.tracks().front().confirmed());
  EXPECT_EQ(tracker.tracks().front().id, 1u);
}

// A coasting track's filter is predicted to every frame: filter_time_ns is the latest frame's time,
// and extrapolating from it (not from last_seen_ns, which counts the coast twice) lands on the
// constant-velocity target. 10 missed frames at 0.1 rad/s: 40 mrad off from last_seen_ns.
TEST(Tracker, ACoastingTracksFilterIsAtTheLatestFrame) {
  constexpr double kRateRadS = 0.1;
  Tracker tracker(TrackerOptions{});
  int64_t t = 0;
  for (int k = 0; k < 20; ++k, t += kFrameNs) {
    tracker.update(t, {detection_at(kRateRadS * 1e-9 * static_cast<double>(t), 0.0, t)}, nullptr);
  }
  const int64_t seen_ns = t - kFrameNs;
  for (int k = 0; k < 10; ++k, t += kFrameNs) tracker.update(t, {}, nullptr);
  ASSERT_EQ(tracker.tracks().size(), 1u);
  const Track& coasting = tracker.tracks().front();
  EXPECT_EQ(coasting.last_seen_ns, seen_ns);
  EXPECT_EQ(coasting.filter_time_ns, t - kFrameNs);
  const int64_t exposure_ns = t;  // a slave frame after the last master frame
  const double truth = kRateRadS * 1e-9 * static_cast<double>(exposure_ns);
  const double dt_s = 1e-9 * static_cast<double>(exposure_ns - coasting.filter_time_ns);
  EXPECT_NEAR(coasting.filter.position_at(dt_s).azimuth_rad, truth, 2e-3);
}

// A target with a record of motion drives behind an occluder: its blob shrinks from the front
// (the visible part ends at the occluder's edge), so the centroid slows to half the rate. The
// shrinking blob is measured with its loss of size as extra uncertainty, and the track leaves
// with 0.72 of its true rate (with the centroid taken at face value: 0.48).
TEST(Tracker, ATargetShrinkingBehindAnOccluderKeepsItsRate) {
  constexpr double kRateRadS = 0.05, kWidthRad = 0.02, kHeightRad = 0.008;
  Tracker tracker(TrackerOptions{});
  auto box = [&](double x0, double x1, int64_t t) {
    Detection d = detection_at(0.5 * (x0 + x1), 0.0, t);
    d.angular_width_rad = x1 - x0;
    d.angular_height_rad = kHeightRad;
    return d;
  };
  int64_t t = 0;
  auto centre = [&](int64_t at) { return kRateRadS * 1e-9 * static_cast<double>(at); };
  for (; centre(t) < 10.0 * kWidthRad; t += kFrameNs) {  // travels 10 of its sizes
    tracker.update(t, {box(centre(t) - kWidthRad / 2, centre(t) + kWidthRad / 2, t)}, nullptr);
  }
  ASSERT_EQ(tracker.tracks().size(), 1u);
  ASSERT_TRUE(tracker.tracks().front().has_travelled);
  const double occluder_edge = centre(t) + kWidthRad / 2;
  for (; occluder_edge - (centre(t) - kWidthRad / 2) > 0.1 * kWidthRad; t += kFrameNs) {
    tracker.update(t, {box(centre(t) - kWidthRad / 2, occluder_edge, t)}, nullptr);
  }
  ASSERT_EQ(tracker.tracks().size(), 1u);
  const Track& track = tracker.tracks().front();
  EXPECT_GT(track.filter.velocity_rad_s().x(), 0.65 * kRateRadS);
  EXPECT_LT(track.filter.velocity_rad_s().x(), 1.05 * kRateRadS);
}

TEST(Tracker, TargetLeavingTheImageKeepsItsTrackForTheConfiguredTime) {
  TrackerOptions o;
  o.keep_alive_out_of_view_s = 1.0;
  o.keep_alive_in_view_s = 0.2;
  Tracker tracker(o);
  const core::BrownConradyCamera cam = make_camera();
  const MasterView view{&cam, camera_at(0.0, 0.0)};
  // Half field of view ~0.57 rad; the target moves right at 0.1 rad/s from az 0.4 and leaves the
  // image (no more detections) once its azimuth passes the image edge.
  const double edge = std::atan(640.0 / kFocalPx);
  const double rate = 0.1;
  int64_t last_detection_ns = -1;
  uint64_t id = 0;
  bool deleted = false;
  for (int k = 0; k < 100 && !deleted; ++k) {
    const int64_t t = k * kFrameNs;
    const double az = 0.4 + rate * t * 1e-9;
    std::vector<Detection> dets;
    if (az < edge - 0.01) {
      dets.push_back(detection_at(az, 0.0, t));
      last_detection_ns = t;
    }
    tracker.update(t, dets, &view);
    if (id == 0 && !tracker.tracks().empty() && tracker.tracks().front().confirmed()) {
      id = tracker.tracks().front().id;
    }
    if (id == 0) continue;
    const double unseen_s = (t - last_detection_ns) * 1e-9;
    const Track* track = tracker.find(id);
    if (unseen_s <= 1.0 - 1e-9) {
      ASSERT_NE(track, nullptr) << "track dropped after " << unseen_s << " s out of view";
      if (unseen_s > 0.3) {
        EXPECT_FALSE(track->in_view);
      }
    } else if (unseen_s > 1.0 + 0.05) {
      EXPECT_EQ(track, nullptr) << "track kept " << unseen_s << " s";
      deleted = true;
    }
  }
  EXPECT_NE(id, 0u);
  EXPECT_TRUE(deleted);
}

TEST(Tracker, InViewMissesUseTheShorterKeepAlive) {
  TrackerOptions o;
  o.keep_alive_in_view_s = 0.2;
  o.keep_alive_out_of_view_s = 5.0;
  Tracker tracker(o);
  const core::BrownConradyCamera cam = make_camera();
  const MasterView view{&cam, camera_at(0.0, 0.0)};
  for (int k = 0; k < 5; ++k)
    tracker.update(k * kFrameNs, {detection_at(0.0, 0.0, k * kFrameNs)}, &view);
  ASSERT_EQ(tracker.tracks().size(), 1u);
  int k = 5;
  for (; k < 40 && !tracker.tracks().empty(); ++k) tracker.update(k * kFrameNs, {}, &view);
  EXPECT_TRUE(tracker.tracks().empty());
  EXPECT_LE((k - 5) * kFrameNs * 1e-9, 0.2 + 0.08);
}

TEST(Tracker, IdsStableWhileTheMasterRotates) {
  // Detections are in world angles: a master rotation between frames changes nothing.
  Tracker tracker(TrackerOptions{});
  const core::BrownConradyCamera cam = make_camera();
  std::vector<uint64_t> ids_before;
  for (int k = 0; k < 60; ++k) {
    const double pan = k < 20 ? 0.0 : std::min(0.2, 0.02 * (k - 20));  // a move mid-way
    const MasterView view{&cam, camera_at(pan, 0.0)};
    const int64_t t = k * kFrameNs;
    tracker.update(t, {detection_at(0.05 + 0.1 * t * 1e-9, 0.0, t), detection_at(-0.1, 0.05, t)},
                   &view);
    if (k == 19) {
      for (const Track& tr : tracker.tracks()) ids_before.push_back(tr.id);
    }
  }
  std::vector<uint64_t> ids_after;
  for (const Track& tr : tracker.tracks()) ids_after.push_back(tr.id);
  EXPECT_EQ(ids_before.size(), 2u);
  EXPECT_EQ(ids_before, ids_after);
}

TEST(Tracker, CrossingTargetsKeepTheirIds) {
  Tracker tracker(TrackerOptions{});
  for (int k = 0; k < 80; ++k) {
    const int64_t t = k * kFrameNs;
    const double s = t * 1e-9;
    // Two targets crossing in azimuth with different elevations.
    tracker.update(
        t, {detection_at(-0.05 + 0.03 * s, 0.0, t), detection_at(0.05 - 0.03 * s, 0.004, t)},
        nullptr);
  }
  ASSERT_EQ(tracker.tracks().size(), 2u);
  // Track 1 started at az -0.05 moving right: it must now be at the right.
  const Track* one = tracker.find(1);
  ASSERT_NE(one, nullptr);
  EXPECT_GT(one->filter.position().azimuth_rad, 0.0);
  EXPECT_GT(one->filter.velocity_rad_s()(0), 0.0);
}

// A target passing behind an occluder: its blob shrinks (the centroid lags, so the track's rate
// drops), vanishes for `gap_frames` and re-emerges further on, outside the coasting track's gate.
// Returns the ids of the confirmed tracks at the end, counts reported deletions, and whether the
// re-emerged target's track counted as moved in the frame it was confirmed.
struct OcclusionRun {
  std::vector<uint64_t> confirmed_ids;
  int deletions = 0;
  int stitches = 0;
  bool moved_when_confirmed_again = false;
};
OcclusionRun run_occlusion(const TrackerOptions& o, double reappear_el_offset_rad,
                           int gap_frames = 15 /* 0.6 s behind the tree */) {
  Tracker tracker(o);
  constexpr double kRate = 0.085;  // rad/s, a car at 150 m
  const int reappear = 28 + gap_frames;
  OcclusionRun run;
  double az = 0.0;
  bool reconfirmed = false;
  for (int k = 0; k < reappear + 27; ++k) {
    const int64_t t = k * kFrameNs;
    std::vector<Detection> dets;
    if (k < 20) {
      az = kRate * t * 1e-9;
    } else if (k < 28) {
      az += (1.0 - 0.1 * (k - 19)) * kRate * kFrameNs * 1e-9;  // shrinking: the centroid slows
    }
    if (k < 28) dets.push_back(detection_at(az, 0.0, t));
    if (k >= reappear) dets.push_back(detection_at(kRate * t * 1e-9, reappear_el_offset_rad, t));
    tracker.update(t, dets, nullptr);
    run.deletions += static_cast<int>(tracker.deleted_last_update().size());
    for (const Track& tr : tracker.tracks()) {
      if (k >= reappear && !reconfirmed && tr.confirmed() && tr.last_seen_ns == t) {
        reconfirmed = true;
        run.moved_when_confirmed_again = tr.has_moved;
      }
    }
  }
  for (const Track& tr : tracker.tracks()) {
    if (tr.confirmed()) {
      run.confirmed_ids.push_back(tr.id);
      run.stitches += tr.stitches;
    }
  }
  return run;
}

TEST(Tracker, TargetReemergingFromAnOcclusionKeepsItsId) {
  const OcclusionRun run = run_occlusion(TrackerOptions{}, 0.0);
  ASSERT_EQ(run.confirmed_ids.size(), 1u);
  EXPECT_EQ(run.confirmed_ids[0], 1u);
  EXPECT_EQ(run.stitches, 1);
  EXPECT_EQ(run.deletions, 0);  // the coasting track ended in its continuation, not deleted

  // Without stitching the same run gives the re-emerged target a new id (the case stitching
  // exists for: it re-emerges outside the coasting track's gate).
  TrackerOptions off;
  off.stitch_velocity_sigma_rad_s = 0.0;
  const OcclusionRun plain = run_occlusion(off, 0.0);
  ASSERT_EQ(plain.confirmed_ids.size(), 1u);
  EXPECT_NE(plain.confirmed_ids[0], 1u);
  EXPECT_EQ(plain.deletions, 1);
}

// Hidden for 2 s, longer than the in-view keep-alive (1 s): the coasting track is deleted (and
// reported), and the target that re-emerges takes its id back, and with it that it has moved, so
// that it is held at once if it stops there. Without the lost tracks' memory, or hidden longer
// than the memory (4 s against 3 s), it is a new target that has not moved yet.
TEST(Tracker, ATargetHiddenLongerThanTheKeepAliveTakesItsIdBackWithinTheMemory) {
  const OcclusionRun run = run_occlusion(TrackerOptions{}, 0.0, 50);
  ASSERT_EQ(run.confirmed_ids.size(), 1u);
  EXPECT_EQ(run.confirmed_ids[0], 1u);
  EXPECT_EQ(run.stitches, 1);
  EXPECT_EQ(run.deletions, 1);  // reported when the keep-alive ran out
  EXPECT_TRUE(run.moved_when_confirmed_again);

  TrackerOptions no_memory;
  no_memory.stitch_memory_s = 0.0;
  const OcclusionRun plain = run_occlusion(no_memory, 0.0, 50);
  ASSERT_EQ(plain.confirmed_ids.size(), 1u);
  EXPECT_NE(plain.confirmed_ids[0], 1u);
  EXPECT_EQ(plain.stitches, 0);
  EXPECT_FALSE(plain.moved_when_confirmed_again);

  const OcclusionRun too_long = run_occlusion(TrackerOptions{}, 0.0, 100);
  ASSERT_EQ(too_long.confirmed_ids.size(), 1u);
  EXPECT_NE(too_long.confirmed_ids[0], 1u);
  EXPECT_EQ(too_long.stitches, 0);
  EXPECT_FALSE(too_long.moved_when_confirmed_again);
}

// A faint target that fragments: for six frames a second blob 8 mrad from its centre (inside its
// 30 mrad box, outside its gate) gives a second confirmed track; then only the target's blob is
// seen. The fragment's track, coasting inside the target's box, is dropped after 3 missed frames
// instead of coasting on as a false track for the keep-alive (1 s).
int confirmed_tracks_after_a_fragment(const TrackerOptions& o) {
  Tracker tracker(o);
  int confirmed = 0;
  for (int k = 0; k < 12; ++k) {
    std::vector<Detection> dets = {detection_at(0.0, 0.0, k * kFrameNs, 0.03)};
    if (k < 6) dets.push_back(detection_at(0.008, 0.0, k * kFrameNs, 0.005));
    tracker.update(k * kFrameNs, dets, nullptr);
    confirmed = 0;
    for (const Track& t : tracker.tracks()) confirmed += t.confirmed() ? 1 : 0;
    if (k == 5) {
      EXPECT_EQ(confirmed, 2);
    }
  }
  return confirmed;
}

TEST(Tracker, ADuplicateTrackCoastingInsideAnotherTargetsBoxIsDropped) {
  EXPECT_EQ(confirmed_tracks_after_a_fragment(TrackerOptions{}), 1);
  TrackerOptions keep;
  keep.drop_coasting_duplicates = false;
  EXPECT_EQ(confirmed_tracks_after_a_fragment(keep), 2);
}

// A car that has travelled passes a bush whose swaying made it a confirmed track: for a few
// frames the detector gives one blob at the bush, inside the bush track's box, and the car's
// track coasts. It is not the bush track's duplicate (it has a record of motion, the bush none):
// it coasts on, is never reported deleted and takes the car's blob again on the far side.
TEST(Tracker, ATravelledTargetMergedIntoClutterIsNotDroppedAsItsDuplicate) {
  Tracker tracker(TrackerOptions{});
  const double rate = 0.085, bush_az = 0.2;  // rad/s; the car reaches the bush at ~2.35 s
  const double bush_size = 0.04, car_size = 0.01;
  std::optional<uint64_t> car_id;
  bool car_deleted = false;
  int merged_frames = 0;
  for (int k = 0; k < 75; ++k) {
    const int64_t t = k * kFrameNs;
    const double car_az = rate * static_cast<double>(t) * 1e-9;
    std::vector<Detection> dets;
    if (std::abs(car_az - bush_az) < 0.5 * bush_size) {
      dets.push_back(detection_at(bush_az, 0.0, t, bush_size + car_size));  // merged
      ++merged_frames;
    } else {
      dets.push_back(detection_at(car_az, 0.0, t, car_size));
      dets.push_back(detection_at(bush_az, 0.0, t, bush_size));
    }
    tracker.update(t, dets, nullptr);
    for (const Track& tr : tracker.tracks()) {
      if (!car_id && tr.confirmed() && tr.has_travelled) car_id = tr.id;
    }
    for (const uint64_t id : tracker.deleted_last_update()) car_deleted |= car_id && id == *car_id;
  }
  ASSERT_TRUE(car_id.has_value());
  EXPECT_GE(merged_frames, 5);
  EXPECT_FALSE(car_deleted) << "the car's track was dropped as the bush track's duplicate";
  const Track* car = tracker.find(*car_id);
  ASSERT_NE(car, nullptr);
  EXPECT_EQ(car->consecutive_misses, 0);
  EXPECT_NEAR(car->filter.position().azimuth_rad, rate * 74 * 0.04, 0.005);
  EXPECT_EQ(car->stitches, 0);
}

TEST(Tracker, ANewTargetFarFromTheCoastingPredictionIsNotStitched) {
  // The "re-emerging" target 0.2 rad above: another target, not the occluded one.
  const OcclusionRun run = run_occlusion(TrackerOptions{}, 0.2);
  ASSERT_EQ(run.confirmed_ids.size(), 1u);
  EXPECT_NE(run.confirmed_ids[0], 1u);
  EXPECT_EQ(run.stitches, 0);
  EXPECT_EQ(run.deletions, 1);
}

TEST(Tracker, TwoVisibleTargetsAreNeverStitched) {
  // A second target appearing near a track that is still seen keeps its own id.
  Tracker tracker(TrackerOptions{});
  for (int k = 0; k < 30; ++k) {
    const int64_t t = k * kFrameNs;
    std::vector<Detection> dets = {detection_at(0.085 * t * 1e-9, 0.0, t)};
    if (k >= 10) dets.push_back(detection_at(0.085 * t * 1e-9 + 0.03, 0.0, t));
    tracker.update(t, dets, nullptr);
  }
  std::vector<uint64_t> ids;
  for (const Track& tr : tracker.tracks()) {
    EXPECT_EQ(tr.stitches, 0);
    if (tr.confirmed()) ids.push_back(tr.id);
  }
  EXPECT_EQ(ids.size(), 2u);
}

// A target drives for 1.6 s, brakes for 0.6 s and stands: its region is held once it has moved,
// while it moves (the stationary clock restarts each time it leaves its size) and for
// stationary_hold_s after it stopped, then released; a tentative track holds nothing, nor a
// confirmed one that never moved (a ghost: the background a parked target left).
TEST(Tracker, HoldsAConfirmedTargetsRegionUntilItHasStoodStillForTheHoldTime) {
  TrackerOptions o;
  o.stationary_hold_s = 2.0;
  Tracker tracker(o);
  const core::BrownConradyCamera cam = make_camera();
  const MasterView view{&cam, camera_at(0.0, 0.0)};
  const double rate = 0.05, size = 0.01;  // rad/s; the target leaves its size every 0.2 s
  const int braking_frame = 40, stop_frame = 55;
  std::vector<HoldRegion> held;
  int first_held_frame = -1, last_held_frame = -1, held_frames = 0;
  double az = 0.0;
  for (int k = 0; k < 200; ++k) {
    const int64_t t = k * kFrameNs;
    const double speed = k < braking_frame
                             ? rate
                             : rate * std::max(0.0, 1.0 - static_cast<double>(k - braking_frame) /
                                                              (stop_frame - braking_frame));
    az += speed * 0.04;
    tracker.update(t, {detection_at(az, 0.02, t, size)}, &view);
    tracker.hold_regions(&held);
    ASSERT_EQ(tracker.tracks().size(), 1u) << "frame " << k;
    if (!tracker.tracks().front().confirmed()) {
      EXPECT_TRUE(held.empty()) << "frame " << k;
      continue;
    }
    if (held.empty()) continue;
    ASSERT_EQ(held.size(), 1u);
    if (first_held_frame < 0) first_held_frame = k;
    last_held_frame = k;
    ++held_frames;
    const Eigen::Vector3d truth = core::direction_from_az_el(az, 0.02);
    EXPECT_LT(core::angle_between(held[0].dir_in_world, truth), 0.5 * size) << "frame " << k;
    // 3/4 of the size each side, plus the lead of the motion.
    EXPECT_GE(held[0].half_width_rad, 0.75 * size) << "frame " << k;
    EXPECT_LE(held[0].half_width_rad, 0.75 * size + 2.0 * rate * Tracker::kHoldLeadS);
    EXPECT_GE(held[0].half_height_rad, 0.75 * size);
  }
  ASSERT_EQ(tracker.tracks().front().id, 1u);
  // Held from when it had been confirmed (frame 2) for Tracker::kHoldMinConfirmedS (it went
  // kMovedSizes of its size from where it was born at frame 10), without a gap.
  EXPECT_EQ(first_held_frame, 2 + 25);
  EXPECT_EQ(held_frames, last_held_frame - first_held_frame + 1);
  // Released 2 s (50 frames) after the last time the target left its size: after the braking
  // began (within one 0.2 s step of the constant speed) and no later than 2 s after the stop.
  EXPECT_GE(last_held_frame, braking_frame - 5 + 50);
  EXPECT_LE(last_held_frame, stop_frame + 50);
  EXPECT_GT(last_held_frame, stop_frame + 30);  // held well into the stand
  // Still tracked after the release (holding only changes what the background learns).
  EXPECT_TRUE(tracker.tracks().front().confirmed());

  // A ghost: confirmed, it wobbles by its own size (its centroid as it separates from the
  // target that left it and erodes) but never goes anywhere.
  Tracker ghost(TrackerOptions{});
  for (int k = 0; k < 100; ++k) {
    const double wobble = k < 30 ? 1.5 * size * k / 30.0 : 1.5 * size;
    ghost.update(k * kFrameNs, {detection_at(0.3 + wobble, 0.02, k * kFrameNs, size)}, &view);
    ghost.hold_regions(&held);
    EXPECT_TRUE(held.empty()) << "frame " << k;
  }
  EXPECT_TRUE(ghost.tracks().front().confirmed());

  TrackerOptions off;
  off.stationary_hold_s = 0.0;
  Tracker no_hold(off);
  az = 0.0;
  for (int k = 0; k < 40; ++k) {
    az += rate * 0.04;
    no_hold.update(k * kFrameNs, {detection_at(az, 0.02, k * kFrameNs, size)}, &view);
    no_hold.hold_regions(&held);
    EXPECT_TRUE(held.empty()) << "frame " << k;
  }
  EXPECT_TRUE(no_hold.tracks().front().confirmed());
}

TEST(TrackerOptions, RejectsBadValues) {
  {
    TrackerOptions bad;
    bad.stitch_velocity_sigma_rad_s = -0.1;
    EXPECT_THROW(bad.check(), std::invalid_argument);
  }
  for (double memory : {-1.0, std::numeric_limits<double>::quiet_NaN()}) {
    TrackerOptions bad;
    bad.stitch_memory_s = memory;
    EXPECT_THROW(bad.check(), std::invalid_argument) << memory;
  }
  {
    TrackerOptions bad;
    bad.stationary_hold_s = -1.0;
    EXPECT_THROW(bad.check(), std::invalid_argument);
    bad.stationary_hold_s = std::numeric_limits<double>::infinity();
    EXPECT_THROW(bad.check(), std::invalid_argument);
  }
  TrackerOptions o;
  o.confirm_hits = 9;
  o.confirm_window = 4;
  EXPECT_THROW(Tracker{o}, std::invalid_argument);
}

std::vector<Track> two_tracks(double area1, double area2) {
  std::vector<Track> v(2);
  v[0].id = 1;
  v[1].id = 2;
  for (Track& t : v) t.status = TrackStatus::kConfirmed;
  v[0].confirmed_at_ns = 0;
  v[1].confirmed_at_ns = 10;
  v[0].angular_width_rad = area1, v[0].angular_height_rad = 1.0;
  v[1].angular_width_rad = area2, v[1].angular_height_rad = 1.0;
  return v;
}

TEST(TargetSelector, LargestWithHysteresis) {
  SelectionOptions o;
  o.rule = SelectionRule::kLargest;
  o.hysteresis_ratio = 1.3;
  o.hysteresis_frames = 3;
  TargetSelector sel(o);
  EXPECT_EQ(sel.update(two_tracks(2.0, 1.0)), 1u);
  // Slightly larger challenger: no switch.
  for (int i = 0; i < 10; ++i) EXPECT_EQ(sel.update(two_tracks(2.0, 2.2)), 1u);
  // Clearly larger: switches after 3 frames, not before.
  EXPECT_EQ(sel.update(two_tracks(2.0, 3.0)), 1u);
  EXPECT_EQ(sel.update(two_tracks(2.0, 3.0)), 1u);
  EXPECT_EQ(sel.update(two_tracks(2.0, 3.0)), 2u);
}

TEST(TargetSelector, OperatorChoiceWinsAndFirstConfirmedIsSticky) {
  TargetSelector sel(SelectionOptions{});
  EXPECT_EQ(sel.update(two_tracks(1.0, 5.0)), 1u);  // first confirmed
  sel.set_operator_choice(2);
  EXPECT_EQ(sel.update(two_tracks(1.0, 5.0)), 2u);
  sel.set_operator_choice(std::nullopt);
  EXPECT_EQ(sel.update(two_tracks(1.0, 5.0)), 2u);  // keeps the current one while it lives
  std::vector<Track> only_one = two_tracks(1.0, 5.0);
  only_one.pop_back();
  EXPECT_EQ(sel.update(only_one), 1u);  // selection deleted: switch at once
  EXPECT_EQ(sel.update({}), std::nullopt);
}

// Two confirmed tracks at one tier of evidence of motion (`base`), track 1 confirmed first and
// larger: lifted a tier (`raise`), track 2 wins at once, whatever the rule; with track 1 lifted
// too, the rule decides again (first_confirmed keeps 2; largest goes back to the larger 1 after
// its hysteresis frames, 5).
void expect_a_higher_tier_wins_at_once(void (*base)(Track&), void (*raise)(Track&)) {
  for (const SelectionRule rule : {SelectionRule::kFirstConfirmed, SelectionRule::kLargest}) {
    SelectionOptions o;
    o.rule = rule;
    TargetSelector sel(o);
    std::vector<Track> tracks = two_tracks(5.0, 1.0);
    base(tracks[0]);
    base(tracks[1]);
    EXPECT_EQ(sel.update(tracks), 1u) << to_string(rule);
    raise(tracks[1]);
    EXPECT_EQ(sel.update(tracks), 2u) << to_string(rule) << ": the raised one, at once";
    raise(tracks[0]);
    std::vector<uint64_t> picked;
    for (int i = 0; i < 10; ++i) picked.push_back(*sel.update(tracks));
    EXPECT_EQ(picked[3], 2u) << to_string(rule);
    EXPECT_EQ(picked[9], rule == SelectionRule::kFirstConfirmed ? 2u : 1u) << to_string(rule);
  }
}

// A swaying bush confirmed first must not keep the selection from a car: a track that has moved
// beats one that never has.
TEST(TargetSelector, AMovedTargetBeatsOneThatNeverMoved) {
  expect_a_higher_tier_wins_at_once([](Track&) {}, [](Track& t) { t.has_moved = true; });
  // With none moved, the rule alone decides.
  TargetSelector sel(SelectionOptions{});
  std::vector<Track> tracks = two_tracks(1.0, 5.0);
  EXPECT_EQ(sel.update(tracks), 1u);
  tracks.erase(tracks.begin());
  EXPECT_EQ(sel.update(tracks), 2u);
}

// A bush that sways or a shadow edge that flickers earns "moved" at times, a car "travelled"
// (8 of its sizes from its birth): the travelled one wins; the operator's choice beats both.
TEST(TargetSelector, ATravelledTargetBeatsOneThatOnlyMoved) {
  expect_a_higher_tier_wins_at_once([](Track& t) { t.has_moved = true; },
                                    [](Track& t) { t.has_travelled = true; });
  TargetSelector sel(SelectionOptions{});
  std::vector<Track> tracks = two_tracks(1.0, 1.0);
  tracks[1].has_moved = tracks[1].has_travelled = true;
  sel.set_operator_choice(1);
  EXPECT_EQ(sel.update(tracks), 1u);
  sel.set_operator_choice(std::nullopt);
  EXPECT_EQ(sel.update(tracks), 2u) << "without the operator, the travelled one at once";
}

TEST(CheckRegion, ReportsWhenTheTargetLeavesTheRegion) {
  const core::BrownConradyCamera cam = make_camera();
  Track t;
  t.filter = AngularKalman({0.0, 0.0}, 1e-4, 1e-4);
  RegionOptions region;
  EXPECT_FALSE(check_region(t, cam, camera_at(0.0, 0.0), region).needed);
  // Master looking 0.4 rad to the right: the target sits far left in the image.
  const MoveRequest r = check_region(t, cam, camera_at(0.4, 0.0), region);
  EXPECT_TRUE(r.needed);
  EXPECT_TRUE(r.target_in_image);
  EXPECT_LT(r.target_px.x(), 0.25 * 1280);
  EXPECT_NEAR(r.target_dir_in_world.y(), 1.0, 1e-9);
}

}  // namespace
}  // namespace ptz::tracking
