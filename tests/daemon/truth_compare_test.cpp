// Scoring TRACK lines against the simulator's truth file (daemon/truth_compare.*).
#include "daemon/truth_compare.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>

namespace ptz::daemon {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

constexpr std::int64_t kFrameNs = 33'333'333;

// A target 200 m north of the master camera (at the ENU origin), and one behind the slave camera:
// the simulator writes no centre_px for it (docs/simulator.md, truth file).
json frame(const std::string& camera, int index, bool car_central) {
  json car = {{"name", "car"}, {"position_m", {0.0, 200.0, 0.0}}, {"in_front", true},
              {"in_image", true}, {"visible_px", 200.0},
              {"centre_px", {car_central ? 640.0 : 1200.0, 400.0}}};
  json walker = {{"name", "walker"}, {"position_m", {0.0, -50.0, 0.0}}, {"in_front", false},
                 {"in_image", false}, {"visible_px", 0.0}};
  return {{"type", "frame"},
          {"camera", camera},
          {"frame", index},
          {"exposure_mid_ns", 1'000'000'000 + index * kFrameNs + (camera == "slave" ? 1000 : 0)},
          {"gimbals", {{"master", {{"camera_position_m", {0.0, 0.0, 0.0}}}}}},
          {"targets", {car, walker}}};
}

json track(int index, double az_deg) {
  return {{"class", "TRACK"}, {"id", 1}, {"mono_ns", 1'000'000'000 + index * kFrameNs + 1000},
          {"az_deg", az_deg}, {"el_deg", 0.0}};
}

TEST(TruthIndex, TargetsBehindTheSlaveCameraDoNotHideTheFrame) {
  const fs::path path =
      fs::temp_directory_path() / ("ptztrack-truth-" + std::to_string(::getpid()) + ".jsonl");
  {
    std::ofstream out(path);
    for (int i = 0; i < 10; ++i) {
      out << frame("master", i, true).dump() << "\n" << frame("slave", i, i >= 5).dump() << "\n";
    }
  }
  TruthIndex truth(path.string(), 1280, 800);
  EXPECT_EQ(truth.skipped_lines(), 0u);
  const auto s = truth.score(track(6, 0.0));
  ASSERT_TRUE(s.has_value()) << "the slave frame was dropped";
  EXPECT_TRUE(s->matched);
  EXPECT_EQ(s->target, "car");
  EXPECT_TRUE(s->in_central_quarter);
  EXPECT_NEAR(s->true_range_m, 200.0, 1e-9);

  // A TRACK 5 mrad off matches, 20 mrad off does not.
  EXPECT_TRUE(truth.score(track(6, 0.005 * 180 / M_PI))->matched);
  EXPECT_FALSE(truth.score(track(6, 0.020 * 180 / M_PI))->matched);

  // Acquired at the first central TRACK: frame 5, 5 frames after the car entered the master.
  std::vector<json> tracks;
  for (int i = 0; i < 10; ++i) tracks.push_back(track(i, 0.0));
  const TruthScore run = truth.score_run(tracks);
  EXPECT_NEAR(run.time_to_acquire_s(), 5 * kFrameNs * 1e-9, 1e-5);  // the slave 1 us later
  EXPECT_EQ(run.slave_frames_after_acquisition, 5);
  EXPECT_EQ(run.in_central_quarter, 5);
  fs::remove(path);
}

// After acquisition the pointing error is the acquired target's in every slave frame, also where
// the TRACK has strayed more than the match gate from it (it coasts on behind a tree): those were
// the frames left out when only matched TRACK lines counted.
TEST(TruthIndex, PointingErrorsCountTheAcquiredTargetWhereTheTrackStrays) {
  const fs::path path =
      fs::temp_directory_path() / ("ptztrack-truth-stray-" + std::to_string(::getpid()) + ".jsonl");
  {
    std::ofstream out(path);
    // The car central in slave frames 0-5, then 560.5 px off the picture centre (1200, 400).
    for (int i = 0; i < 10; ++i) {
      out << frame("master", i, true).dump() << "\n" << frame("slave", i, i < 6).dump() << "\n";
    }
  }
  TruthIndex truth(path.string(), 1280, 800);
  std::vector<json> tracks;
  for (int i = 0; i < 10; ++i) tracks.push_back(track(i, i < 6 ? 0.0 : 0.030 * 180 / M_PI));
  EXPECT_FALSE(truth.score(tracks.back())->matched);
  const TruthScore run = truth.score_run(tracks);
  EXPECT_EQ(run.slave_frames_after_acquisition, 10);
  EXPECT_EQ(run.in_central_quarter, 6);
  EXPECT_NEAR(run.pointing_error_p50_px, std::hypot(0.5, 0.5), 1e-9);  // (640, 400): central
  EXPECT_NEAR(run.pointing_error_p95_px, std::hypot(1200.0 - 639.5, 400.0 - 399.5), 1e-9);
  fs::remove(path);
}

}  // namespace
}  // namespace ptz::daemon
