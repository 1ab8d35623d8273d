// The simulated rig as one object: the world, one pre-rendered panorama per gimbal, one renderer per
// camera, one DriveDynamics per driven joint, the true gimbal kinematics, and a short history of
// joint angles so that a frame can be rendered from the pose at any instant of its exposure.
//
// Time is "scenario time": seconds since the scenario started. In real-time mode it is steady_clock
// minus the start; in virtual mode it only advances when advance_to() is called.
//
// Joint frames: a drive's mechanical position (DriveDynamics::true_position_rad) is the encoder
// joint angle the kinematic model takes (core::GimbalKinematics::world_from_camera applies the
// encoder zero offsets and axis errors). Homing moves a drive's encoder frame, not the pose.
#pragma once

#include <Eigen/Geometry>
#include <array>
#include <deque>
#include <memory>
#include <mutex>
#include <vector>

#include "core/gimbal.hpp"
#include "sim/drive_dynamics.hpp"
#include "sim/render.hpp"
#include "sim/scenario.hpp"
#include "sim/world.hpp"

namespace ptz::sim {

struct JointSample {
  double t_s = 0.0;
  core::JointAngles joints;
  double zoom = 0.0;  // the gimbal's lens zoom position (slave with a zoom drive; else unused)
};

class RigSim {
 public:
  static constexpr double kHistoryS = 2.0;     // joint history kept for exposure look-ups
  static constexpr double kStepS = 0.001;      // drive integration step of advance_to()

  RigSim(const Scenario& scenario, RenderOptions options = {});
  // Drives only (ptztrack-sim --replay): drive models, kinematics and joint history; no world,
  // panoramas or renderers (camera_count() is 0, world() and render() must not be called).
  struct DrivesOnly {};
  RigSim(const Scenario& scenario, DrivesOnly);

  const Scenario& scenario() const { return scenario_; }
  const World& world() const { return *world_; }
  const core::GimbalKinematics& kinematics(GimbalRole g) const {
    return g == GimbalRole::kMaster ? master_ : slave_;
  }
  size_t camera_count() const { return renderers_.size(); }
  CameraRenderer& renderer(size_t i) { return *renderers_[i]; }
  int camera_index(const std::string& name) const;  // -1 if absent

  // The drive model of a gimbal joint (nullptr: the joint is fixed at its initial angle) and of a
  // named drive. Callers that touch them concurrently with advance_to() hold mutex().
  DriveDynamics* drive(GimbalRole g, Joint j);
  DriveDynamics* drive(const std::string& name);
  const std::vector<DriveSpec>& drive_specs() const { return scenario_.drives; }

  // Steps every drive to scenario time t (no-op if t <= time()) and records the joint history.
  void advance_to(double t_s);
  double time() const { return time_s_; }

  // True joint angles / camera pose of a gimbal at scenario time t (interpolated in the history;
  // clamped to its ends).
  core::JointAngles joints_at(GimbalRole g, double t_s) const;
  Eigen::Isometry3d world_from_camera(GimbalRole g, double t_s) const;

  // Copy of a gimbal's joint history over [t0, t1] (plus the samples around it), so that a frame
  // can be rendered without holding mutex() while the drives keep stepping.
  std::vector<JointSample> history(GimbalRole g, double t0_s, double t1_s) const;
  static core::JointAngles interpolate(const std::vector<JointSample>& h, double t_s);
  static double interpolate_zoom(const std::vector<JointSample>& h, double t_s);

  // The zoom drive of camera i's lens, or nullptr (the lens then stays at its scenario `zoom`:
  // the renderer is never re-zoomed and every frame is as without zoom drives).
  const DriveDynamics* zoom_drive(size_t camera) const;
  // The true (mechanical) zoom position of a gimbal's lens at scenario time t (history; its
  // start value without a zoom drive). Caller holds mutex() as for joints_at().
  double zoom_at(GimbalRole g, double t_s) const;

  // Renders camera i's frame with exposure mid-point t_mid (history must cover the exposure).
  void render(size_t camera, double t_mid_s, std::uint64_t frame_index, std::uint8_t* out,
              std::vector<TargetTruth>* truth);

  std::mutex& mutex() { return mutex_; }

 private:
  void make_drives();
  Scenario scenario_;
  std::unique_ptr<World> world_;
  core::GimbalKinematics master_, slave_;
  std::vector<Panorama> panoramas_;  // [0] master, [1] slave
  std::vector<std::unique_ptr<CameraRenderer>> renderers_;
  std::vector<std::unique_ptr<DriveDynamics>> drives_;  // parallel to scenario_.drives
  std::array<std::array<DriveDynamics*, 3>, 2> joint_drive_{};  // [gimbal][pan, tilt, zoom]
  std::array<double, 2> initial_zoom_{};  // each gimbal's camera lens `zoom` at start
  std::array<std::deque<JointSample>, 2> history_;
  double time_s_ = 0.0;
  std::mutex mutex_;
};

}  // namespace ptz::sim
