// The tracking loop end to end on the simulator's virtual clock (in-process devices, the default
// scenario): acquisition within 2 s, the target in the slave's central quarter in >= 95 % of slave
// frames after acquisition, no set-point outside the soft limits. The calibration is the
// simulator's true rig (see daemon/virtual_run.hpp).
//
// Range: within 2 sigma of the truth in >= 90 % of the ranged samples, and the ranges unbiased
// (median relative error within 3 %) and precise (median |relative error| below 4 %). The master ray
// is the cross-view match of the slave's located point in the master frame exposed nearest in
// time (docs/daemon.md, "Range and sigma"); before it (master ray = the track) the master blob
// centroid's 1-2 px error gave 57 % within 2 sigma and 12 % median |error|.
#include "daemon/virtual_run.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

namespace ptz::daemon {
namespace {

TEST(PipelineVirtual, DefaultScenarioAcquiresKeepsAndRanges) {
  VirtualRunOptions options;
  options.scenario_path = std::string(PTZ_SOURCE_DIR) + "/sim/scenarios/default.toml";
  options.duration_s = 60.0;  // the whole scenario: the car crosses 120 deg, 200-400 m
  std::vector<double> rel, abs_rel;
  const VirtualRunSummary s = run_virtual_pipeline(options, [&](const VirtualSample& v) {
    if (v.has_range && v.truth_matched) {
      rel.push_back((v.range_m - v.true_range_m) / v.true_range_m);
      abs_rel.push_back(std::abs(rel.back()));
    }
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
}

}  // namespace
}  // namespace ptz::daemon
