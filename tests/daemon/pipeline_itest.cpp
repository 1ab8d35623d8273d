// The tracking loop end to end on the simulator's virtual clock (in-process devices, the default
// scenario): acquisition within 2 s, the target in the slave's central quarter in >= 95 % of slave
// frames after acquisition, no set-point outside the soft limits. The calibration is the
// simulator's true rig (see daemon/virtual_run.hpp).
//
// Range: within 2 sigma of the truth in >= 90 % of the ranged samples, and the ranges unbiased
// (median relative error within 3 %) and precise (median |relative error| below 4 %). The master
// ray is the cross-view match of the slave's located point in the master frame exposed nearest in
// time (docs/daemon.md, "Range and sigma"); before it (master ray = the track) the master blob
// centroid's 1-2 px error gave 57 % within 2 sigma and 12 % median |error|.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "daemon/virtual_run.hpp"

namespace ptz::daemon {
namespace {

TEST(PipelineVirtual, DefaultScenarioAcquiresKeepsAndRanges) {
  VirtualRunOptions options;
  options.scenario_path = std::string(PTZ_SOURCE_DIR) + "/sim/scenarios/default.toml";
  options.duration_s = 60.0;  // the whole scenario: the car crosses 120 deg, 200-400 m
  std::vector<double> rel, abs_rel, stopped_error_px;
  const VirtualRunSummary s = run_virtual_pipeline(options, [&](const VirtualSample& v) {
    if (v.has_range && v.truth_matched) {
      rel.push_back((v.range_m - v.true_range_m) / v.true_range_m);
      abs_rel.push_back(std::abs(rel.back()));
    }
    // The car stands still from 40 s: settled by 45 s.
    if (v.truth_matched && v.time_s >= 45.0) stopped_error_px.push_back(v.pointing_error_px);
  });
  auto median = [](std::vector<double> v) {
    if (v.empty()) return 0.0;
    std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2), v.end());
    return v[v.size() / 2];
  };
  const double median_rel = median(rel), median_abs_rel = median(abs_rel);
  std::printf("pipeline virtual: range median error %+.2f %%, median |error| %.2f %%\n",
              100.0 * median_rel, 100.0 * median_abs_rel);
  std::printf("pipeline virtual: target in master at %.2f s, acquired at %.2f s (%.2f s); "
              "central quarter %d/%d; range within 2 sigma %d/%d; pointing error p50 %.1f px "
              "p95 %.1f px; set-points outside limits %d; %llu+%llu frames in %.1f s wall\n",
              s.target_first_in_master_s, s.acquired_s, s.time_to_acquire_s(), s.in_central_quarter,
              s.slave_frames_after_acquisition, s.range_within_2sigma, s.range_samples,
              s.pointing_error_p50_px, s.pointing_error_p95_px, s.setpoints_outside_limits,
              static_cast<unsigned long long>(s.master_frames),
              static_cast<unsigned long long>(s.slave_frames), s.wall_s);
  EXPECT_EQ(s.setpoints_outside_limits, 0);
  ASSERT_GE(s.target_first_in_master_s, 0.0) << "no target ever entered the master image";
  ASSERT_GE(s.acquired_s, 0.0) << "the slave never had the target in its central quarter";
  EXPECT_LE(s.time_to_acquire_s(), 2.0);
  ASSERT_GT(s.slave_frames_after_acquisition, 0);
  EXPECT_GE(static_cast<double>(s.in_central_quarter) / s.slave_frames_after_acquisition, 0.95);
  ASSERT_GT(s.range_samples, 0);  // the slave ray is measured and triangulated
  // Ranges for most slave frames after acquisition (epipolar rejections and missed matches aside).
  EXPECT_GE(static_cast<double>(s.range_samples) / s.slave_frames_after_acquisition, 0.8);
  EXPECT_GE(static_cast<double>(s.range_within_2sigma) / s.range_samples, 0.90);
  EXPECT_LE(std::abs(median_rel), 0.03);
  EXPECT_LE(median_abs_rel, 0.04);
  // The stopped car at the centre of the slave's picture, not at its principal point: the lens's
  // principal point drifts with zoom, (+5.5, -3.5) px from the centre at zoom 0.5 (7.0 px measured
  // when the closed loop centred the boresight).
  ASSERT_GT(stopped_error_px.size(), 100u);
  const double stopped_p50 = median(stopped_error_px);
  std::printf("pipeline virtual: stopped car %.1f px from the picture centre (p50 of %zu)\n",
              stopped_p50, stopped_error_px.size());
  EXPECT_LE(stopped_p50, 2.0);
}

// The default scenario with other seeds (other trees, buildings and noise), in which the real-time
// test's car was lost at its stop at 40 s (docs/tracking.md, "Stopped targets"): seed 6, the car
// re-emerges from behind a tree 0.2 s before it stops, after its coasting track was deleted, and
// the new track had not moved, so it was not held and was learnt away; seed 20, the car at 400 m
// is two working pixels high and the 3x3 opening erased it at the stop. It must be in the slave's
// central quarter from 7 s after the stop to the end.
class StoppedCarSeeds : public ::testing::TestWithParam<int> {};

TEST_P(StoppedCarSeeds, TheStoppedCarStaysTracked) {
  std::ifstream in(std::string(PTZ_SOURCE_DIR) + "/sim/scenarios/default.toml");
  std::stringstream text;
  text << in.rdbuf();
  std::string scenario = text.str();
  const std::string seed_line = "seed = 42";
  const auto at = scenario.find(seed_line);
  ASSERT_NE(at, std::string::npos) << "the default scenario's seed line moved";
  scenario.replace(at, seed_line.size(), "seed = " + std::to_string(GetParam()));
  const std::filesystem::path path =
      std::filesystem::temp_directory_path() /
      ("ptztrack-seed-" + std::to_string(GetParam()) + "-" + std::to_string(::getpid()) + ".toml");
  std::ofstream(path) << scenario;

  VirtualRunOptions options;
  options.scenario_path = path.string();
  options.duration_s = 60.0;
  int stopped = 0, stopped_central = 0;
  run_virtual_pipeline(options, [&](const VirtualSample& v) {
    if (v.time_s < 47.0) return;
    ++stopped;
    stopped_central += v.truth_matched && v.in_central_quarter;
  });
  std::filesystem::remove(path);
  std::printf("seed %d: from 7 s after the stop, %d/%d slave frames with the car central\n",
              GetParam(), stopped_central, stopped);
  EXPECT_GT(stopped, 300);  // 13 s at 30 fps: every slave frame has the car selected
  EXPECT_GE(stopped_central, 0.95 * stopped);
}

INSTANTIATE_TEST_SUITE_P(PipelineVirtual, StoppedCarSeeds, ::testing::Values(6, 20));

}  // namespace
}  // namespace ptz::daemon
