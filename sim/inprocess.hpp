// In-process devices for the virtual-clock mode: a drivers::Camera that renders on demand and a
// drivers::Axis over the rig's DriveDynamics. No sockets, no threads, no sleeping: time is the
// rig's scenario time and only moves forward when a camera takes its next frame (or the owner calls
// RigSim::advance_to). TimeNs values are virtual: scenario seconds * 1e9.
//
// take_latest() renders this camera's next scheduled frame (frame k exposes from k / frame_rate_hz),
// advancing the rig's clock to the end of that exposure; the timeout is ignored (a virtual frame is
// always there). Same scenario, same calls -> same bytes.
#pragma once

#include <string>

#include "drivers/axis.hpp"
#include "drivers/camera.hpp"
#include "sim/rig_sim.hpp"
#include "sim/truth.hpp"

namespace ptz::sim {

inline drivers::TimeNs virtual_ns(double t_s) {
  return static_cast<drivers::TimeNs>(std::llround(t_s * 1e9));
}

// Scenario time of camera `spec`'s frame k: exposure mid-point.
double frame_mid_time(const CameraSpec& spec, std::uint64_t k);

class InProcessCamera final : public drivers::Camera {
 public:
  // `truth` may be null. The rig (and truth writer) must outlive the camera.
  InProcessCamera(RigSim& rig, const std::string& camera_name, TruthWriter* truth = nullptr);
  const std::string& name() const override { return name_; }
  void configure() override;
  void activate() override { active_ = true; }
  void deactivate() override { active_ = false; }
  drivers::CycleResult take_latest(drivers::Frame* frame, drivers::TimeNs timeout_ns) override;
  drivers::CameraCounters counters() const override { return counters_; }
  // Scenario time of the next frame's exposure mid-point.
  double next_frame_time() const;
  const std::vector<TargetTruth>& last_truth() const { return truth_targets_; }

 private:
  RigSim* rig_;
  std::string name_;
  TruthWriter* truth_;
  int index_ = -1;
  bool active_ = false;
  std::uint64_t next_frame_ = 0;
  drivers::CameraCounters counters_;
  std::vector<TargetTruth> truth_targets_;
};

class InProcessAxis final : public drivers::Axis {
 public:
  // Cyclic set-points are interpolated over this period (the daemon's control period).
  static constexpr double kDefaultCyclePeriodS = 0.01;
  InProcessAxis(RigSim& rig, const std::string& drive_name,
                double cycle_period_s = kDefaultCyclePeriodS);
  const std::string& name() const override { return name_; }
  void configure() override;
  void activate() override;
  void deactivate() override;
  drivers::CycleResult read(drivers::AxisState* state) override;
  drivers::CycleResult write_position(double position_rad) override;
  drivers::CycleResult set_mode(drivers::AxisMode mode) override;
  drivers::CycleResult home() override;
  drivers::CycleResult quick_stop() override;
  drivers::CycleResult fault_reset() override;
  const drivers::AxisLimits& limits() const override { return limits_; }

 private:
  RigSim* rig_;
  std::string name_;
  double period_s_;
  DriveDynamics* drive_ = nullptr;
  drivers::AxisLimits limits_;
  drivers::AxisMode mode_ = drivers::AxisMode::kProfilePosition;
};

// Stand-alone virtual run (ptztrack-sim --virtual, the benchmark, the determinism test): renders
// every frame of every camera in time order up to `duration_s`. With `autopilot`, each gimbal's
// drives are enabled and slewed every kAutopilotPeriodS to the first target in view of the master
// (so frames contain slews and motion blur).
//
// With `parallel_cameras` and no truth writer, camera 0 renders on the calling thread and every
// other camera on a thread of its own, overlapping with the next frames' drive stepping: each
// frame is still rendered from the joint history at its exposure (a copy taken in schedule order)
// and each camera's frames in order, so the frames and hashes are those of the serial run.
struct VirtualRunOptions {
  double duration_s = 0.0;
  bool autopilot = true;
  TruthWriter* truth = nullptr;
  double drive_sample_period_s = 0.01;  // drive truth samples
  bool parallel_cameras = true;  // ignored (serial) when truth is set
};
struct VirtualRunResult {
  std::uint64_t frames = 0;
  std::uint64_t combined_hash = 0;  // FNV-1a over every frame hash, in order
  std::vector<std::uint64_t> frame_hashes;
  double sim_time_s = 0.0;
};
inline constexpr double kAutopilotPeriodS = 0.1;
VirtualRunResult run_virtual(RigSim& rig, const VirtualRunOptions& options);

}  // namespace ptz::sim
