// ptztrack-calib's simulator back-end (linked into the executable and the tests, never into
// ptz_calibration): the simulated rig in process on its virtual clock, behind drivers::Camera and
// drivers::Axis, plus what a calibration may know of it before it starts (datasheets, survey) and
// the comparison of a fitted rig with the scenario's ground truth.
#pragma once

#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "calibration/pairs_session.hpp"
#include "core/pointing_map.hpp"
#include "sim/inprocess.hpp"
#include "sim/rig_sim.hpp"
#include "sim/scenario.hpp"

namespace ptz::calibration {

// Latest-frame-wins camera on the virtual clock (like the GigE Vision driver): take_latest returns
// the newest frame whose exposure has ended, or waits (advances the rig) for the next one.
class SimLatestFrameCamera final : public drivers::Camera {
 public:
  SimLatestFrameCamera(sim::RigSim& rig, const std::string& name);
  const std::string& name() const override { return name_; }
  void configure() override;
  void activate() override { active_ = true; }
  void deactivate() override { active_ = false; }
  drivers::CycleResult take_latest(drivers::Frame* frame, drivers::TimeNs timeout_ns) override;
  drivers::CameraCounters counters() const override { return counters_; }
  // Test hook: the camera stops answering (every take_latest times out).
  void set_dead(bool dead) { dead_ = dead; }

 private:
  sim::RigSim* rig_;
  std::string name_;
  int index_ = -1;
  bool active_ = false, dead_ = false;
  std::int64_t next_frame_ = 0;
  drivers::CameraCounters counters_;
  std::vector<sim::TargetTruth> truth_;
};

// The whole simulated rig in process: cameras, four axes, the clock.
class SimRigDevices {
 public:
  explicit SimRigDevices(const sim::Scenario& scenario);
  RigDevices devices();
  sim::RigSim& rig() { return *rig_; }
  SimLatestFrameCamera& master_camera() { return *master_cam_; }
  SimLatestFrameCamera& slave_camera() { return *slave_cam_; }

 private:
  std::unique_ptr<sim::RigSim> rig_;
  std::unique_ptr<SimLatestFrameCamera> master_cam_, slave_cam_;
  std::vector<std::unique_ptr<sim::InProcessAxis>> axes_;  // master pan, tilt, slave pan, tilt
};

// What the session knows of the simulated rig before calibrating: the master's datasheet focal
// length (`master_focal_guess_px`), centred principal point, no distortion; the slave's intrinsics
// at its working zoom (what the zoom session measures; here the lens table); the slave position
// from the survey (scenario positions plus `survey_error_m`); the master height above the ground.
struct SimNominalOptions {
  double master_focal_guess_px = 1100.0;
  Eigen::Vector3d survey_error_m{0.0, 0.0, 0.0};
};
RigNominal sim_nominal(const sim::Scenario& scenario, const SimNominalOptions& options = {});

// Fitted rig model against the scenario's truth, in the fit's gauge (world = master base with the
// master's pan zero and pan-axis tilt removed; the slave base rotation absorbing its pan zero and
// pan-axis tilt). The simulator renders the static scene from the gimbal centre (rotation only), so
// the camera offsets the images carry are zero whatever the scenario says; both are reported.
// `world_frame`: the fitted rig taken as ENU (right only with a heading, fit --landmark);
// `aligned`: after the rotation that best maps the fitted master's rays onto the true ones.
nlohmann::json compare_with_scenario(const core::RigModel& fitted, const sim::Scenario& scenario);

// Where the scenario's master sees a surveyed ENU point at `master` encoder angles (the true rig
// and lens; what an operator sighting a landmark measures); nullopt when it is outside the image.
std::optional<Eigen::Vector2d> sight_landmark(const sim::Scenario& scenario,
                                              const core::JointAngles& master,
                                              const Eigen::Vector3d& enu_m);
// The same for the slave's camera at `slave` encoder angles (at the scenario's slave zoom).
std::optional<Eigen::Vector2d> sight_in_slave(const sim::Scenario& scenario,
                                              const core::JointAngles& slave,
                                              const Eigen::Vector3d& enu_m);
// The scenario's slave encoder angles that centre a world (scenario ENU) point in its image (the
// true rig; the branch nearest `near`); nullopt if the slave cannot point there.
std::optional<core::JointAngles> centre_slave_on(const sim::Scenario& scenario,
                                                 const Eigen::Vector3d& enu_m,
                                                 const core::JointAngles& near);

}  // namespace ptz::calibration
