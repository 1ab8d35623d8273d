// The whole tracking loop on the simulator's virtual clock: in-process cameras and drives of a
// scenario, the TrackingPipeline, a 100 Hz control tick, the master re-centring in profile-position
// moves. Faster than real time and deterministic. Used by `ptztrackd --simulate`, the pipeline
// benchmark's virtual mode and the end-to-end test.
//
// Calibration: the simulator's true rig (RigModel over the true kinematics and lens). This isolates
// the loop's own error; the calibration sessions measure theirs separately.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <string>
#include <vector>

#include "daemon/pipeline.hpp"

namespace ptz::daemon {

struct VirtualRunOptions {
  std::string scenario_path;
  double duration_s = 20.0;          // clamped to the scenario's duration
  double control_period_s = 0.01;
  double master_move_interval_s = 1.0;  // at most one master re-centring move per interval
};

// One slave frame of the selected target, with the simulator's truth beside it.
struct VirtualSample {
  double time_s = 0.0;
  std::uint64_t track_id = 0;
  core::AzEl direction;                 // the track's world az/el
  bool has_range = false;
  double range_m = 0.0, range_sigma_m = 0.0;
  double true_range_m = 0.0;            // truth: master camera centre to the target centre
  bool truth_matched = false;           // a truth target lies within 10 mrad of the track
  bool in_central_quarter = false;      // truth centre inside the slave's central quarter
  double pointing_error_px = 0.0;       // truth centre to the slave image centre
  Eigen::Vector3d position_in_world = Eigen::Vector3d::Zero();
  // Residuals against the truth (valid when truth_matched and has_range). Angular errors of the
  // triangulated rays against the true directions from their origins to the target centre, split
  // into the component in the epipolar plane (the one that moves the range) and across it.
  double master_err_in_plane_rad = 0.0, master_err_across_rad = 0.0;
  double slave_err_in_plane_rad = 0.0, slave_err_across_rad = 0.0;
  double master_prediction_s = 0.0;
  Eigen::Vector2d slave_locate_err_px = Eigen::Vector2d::Zero();  // located - true centre pixel
  double master_centroid_err_px = 0.0;  // last master detection of the track - true centre (x)
  double master_centroid_err_y_px = 0.0;
};

struct VirtualRunSummary {
  double target_first_in_master_s = -1.0;  // first master frame with a target in the image
  double acquired_s = -1.0;  // first slave frame with the selected target in the central quarter
  int slave_frames_after_acquisition = 0;
  int in_central_quarter = 0;
  int range_samples = 0, range_within_2sigma = 0;
  int setpoints_outside_limits = 0;
  std::uint64_t ranges_gated = 0;  // ranges refused as inconsistent with the track's recent ones
  std::uint64_t master_frames = 0, slave_frames = 0;
  double pointing_error_p50_px = -1.0, pointing_error_p95_px = -1.0;
  double wall_s = 0.0, cpu_s = 0.0;  // cost of the run
  double time_to_acquire_s() const {
    return acquired_s < 0 || target_first_in_master_s < 0 ? -1.0
                                                           : acquired_s - target_first_in_master_s;
  }
};

// Throws sim::ScenarioError / std::runtime_error for a bad scenario.
VirtualRunSummary run_virtual_pipeline(const VirtualRunOptions& options,
                                       const std::function<void(const VirtualSample&)>& on_sample = {});

}  // namespace ptz::daemon
