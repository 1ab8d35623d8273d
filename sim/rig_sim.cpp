#include "sim/rig_sim.hpp"

#include "core/angles.hpp"

#include <algorithm>
#include <cmath>

namespace ptz::sim {
namespace {

constexpr double kPanoramaPadMarginRad = 0.1;
constexpr double kHardLimitMarginRad = 0.05;  // mechanical stops just past the soft limits

core::GimbalKinematics make_kinematics(const GimbalSpec& g) {
  Eigen::Isometry3d world_from_base = Eigen::Isometry3d::Identity();
  world_from_base.translation() = g.position_m;
  // base_yaw is clockwise from north seen from above: a negative rotation about up.
  world_from_base.linear() = Eigen::AngleAxisd(-g.base_yaw_rad, Eigen::Vector3d::UnitZ()).matrix();
  return core::GimbalKinematics(world_from_base, g.offsets);
}

int gi(GimbalRole g) { return g == GimbalRole::kMaster ? 0 : 1; }
int ji(Joint j) { return j == Joint::kPan ? 0 : j == Joint::kTilt ? 1 : 2; }

// Joint angles at t, linear between the samples around it (held before the first, after the
// last); `h` is non-empty and ordered by time (the rig's deque or a copied history).
template <class Samples>
core::JointAngles interpolate_samples(const Samples& h, double t) {
  if (t <= h.front().t_s) return h.front().joints;
  if (t >= h.back().t_s) return h.back().joints;
  auto it = std::lower_bound(h.begin(), h.end(), t,
                             [](const JointSample& s, double v) { return s.t_s < v; });
  const JointSample& b = *it;
  const JointSample& a = *(it - 1);
  const double w = (t - a.t_s) / std::max(b.t_s - a.t_s, 1e-12);
  return {a.joints.pan_rad + w * (b.joints.pan_rad - a.joints.pan_rad),
          a.joints.tilt_rad + w * (b.joints.tilt_rad - a.joints.tilt_rad)};
}

}  // namespace

RigSim::RigSim(const Scenario& scenario, RenderOptions options)
    : scenario_(scenario),
      world_(std::make_unique<World>(scenario_)),
      master_(make_kinematics(scenario_.master)),
      slave_(make_kinematics(scenario_.slave)) {
  // Panorama padding: the widest field of any camera.
  double pad = 0.0;
  for (const auto& c : scenario_.cameras) {
    pad = std::max(pad, CameraRenderer::max_field_angle(*CameraRenderer::make_model(c, c.lens.zoom)));
    // A zoomed lens: also its widest field (the drive may go anywhere in its travel).
    if (const DriveSpec* z = scenario_.drive_for(c.gimbal, Joint::kZoom)) {
      for (double at : {z->min_rad, z->max_rad}) {
        pad = std::max(pad, CameraRenderer::max_field_angle(*CameraRenderer::make_model(c, at)));
      }
    }
  }
  pad = std::min(pad + kPanoramaPadMarginRad, core::kPi);
  panoramas_.push_back(world_->render_panorama(scenario_.master.position_m, pad));
  panoramas_.push_back(world_->render_panorama(scenario_.slave.position_m, pad));
  for (size_t i = 0; i < scenario_.cameras.size(); ++i) {
    const CameraSpec& c = scenario_.cameras[i];
    renderers_.push_back(std::make_unique<CameraRenderer>(
        c, *world_, panoramas_[static_cast<size_t>(gi(c.gimbal))], static_cast<int>(i), options));
  }
  make_drives();
}

RigSim::RigSim(const Scenario& scenario, DrivesOnly)
    : scenario_(scenario),
      master_(make_kinematics(scenario_.master)),
      slave_(make_kinematics(scenario_.slave)) {
  make_drives();
}

void RigSim::make_drives() {
  for (const CameraSpec& c : scenario_.cameras) initial_zoom_[static_cast<size_t>(gi(c.gimbal))] = c.lens.zoom;
  for (size_t i = 0; i < scenario_.drives.size(); ++i) {
    const DriveSpec& d = scenario_.drives[i];
    const GimbalSpec& g = scenario_.gimbal(d.gimbal);
    DriveDynamicsOptions o;
    o.max_velocity_rad_s = d.max_velocity_rad_s;
    o.max_acceleration_rad_s2 = d.max_acceleration_rad_s2;
    o.quick_stop_deceleration_rad_s2 = 2.0 * d.max_acceleration_rad_s2;
    o.encoder_bits = d.encoder_bits;
    o.repeatability_rad = d.repeatability_rad;
    o.following_error_window_rad = d.following_error_window_rad;
    o.hard_min_rad = d.min_rad - kHardLimitMarginRad;
    o.hard_max_rad = d.max_rad + kHardLimitMarginRad;
    o.initial_position_rad = d.joint == Joint::kPan    ? g.initial_pan_rad
                             : d.joint == Joint::kTilt ? g.initial_tilt_rad
                                                       : initial_zoom_[static_cast<size_t>(gi(d.gimbal))];
    o.seed = hash64(scenario_.seed, 0xD0, i);
    drives_.push_back(std::make_unique<DriveDynamics>(o));
    joint_drive_[static_cast<size_t>(gi(d.gimbal))][static_cast<size_t>(ji(d.joint))] =
        drives_.back().get();
  }
  for (GimbalRole g : {GimbalRole::kMaster, GimbalRole::kSlave}) {
    const DriveDynamics* zoom = joint_drive_[static_cast<size_t>(gi(g))][2];
    history_[static_cast<size_t>(gi(g))].push_back(
        {0.0, joints_at(g, 0.0),
         zoom ? zoom->true_position_rad() : initial_zoom_[static_cast<size_t>(gi(g))]});
  }
}

int RigSim::camera_index(const std::string& name) const {
  for (size_t i = 0; i < scenario_.cameras.size(); ++i) {
    if (scenario_.cameras[i].name == name) return static_cast<int>(i);
  }
  return -1;
}

DriveDynamics* RigSim::drive(GimbalRole g, Joint j) {
  return joint_drive_[static_cast<size_t>(gi(g))][static_cast<size_t>(ji(j))];
}

DriveDynamics* RigSim::drive(const std::string& name) {
  for (size_t i = 0; i < scenario_.drives.size(); ++i) {
    if (scenario_.drives[i].name == name) return drives_[i].get();
  }
  return nullptr;
}

void RigSim::advance_to(double t) {
  while (time_s_ < t) {
    const double dt = std::min(kStepS, t - time_s_);
    for (auto& d : drives_) d->step(dt);
    time_s_ += dt;
    for (int g = 0; g < 2; ++g) {
      core::JointAngles j;
      const GimbalSpec& spec = g == 0 ? scenario_.master : scenario_.slave;
      const DriveDynamics* pan = joint_drive_[static_cast<size_t>(g)][0];
      const DriveDynamics* tilt = joint_drive_[static_cast<size_t>(g)][1];
      j.pan_rad = pan ? pan->true_position_rad() : spec.initial_pan_rad;
      j.tilt_rad = tilt ? tilt->true_position_rad() : spec.initial_tilt_rad;
      const DriveDynamics* zoom = joint_drive_[static_cast<size_t>(g)][2];
      auto& h = history_[static_cast<size_t>(g)];
      h.push_back({time_s_, j, zoom ? zoom->true_position_rad() : initial_zoom_[static_cast<size_t>(g)]});
      while (h.size() > 2 && h.front().t_s < time_s_ - kHistoryS) h.pop_front();
    }
  }
}

core::JointAngles RigSim::joints_at(GimbalRole g, double t) const {
  const auto& h = history_[static_cast<size_t>(gi(g))];
  if (h.empty()) {
    const GimbalSpec& spec = scenario_.gimbal(g);
    const DriveDynamics* pan = joint_drive_[static_cast<size_t>(gi(g))][0];
    const DriveDynamics* tilt = joint_drive_[static_cast<size_t>(gi(g))][1];
    return {pan ? pan->true_position_rad() : spec.initial_pan_rad,
            tilt ? tilt->true_position_rad() : spec.initial_tilt_rad};
  }
  return interpolate_samples(h, t);
}

std::vector<JointSample> RigSim::history(GimbalRole g, double t0, double t1) const {
  const auto& h = history_[static_cast<size_t>(gi(g))];
  std::vector<JointSample> out;
  for (size_t i = 0; i < h.size(); ++i) {
    const bool before_next = i + 1 < h.size() && h[i + 1].t_s < t0;
    const bool after_prev = i > 0 && h[i - 1].t_s > t1;
    if (!before_next && !after_prev) out.push_back(h[i]);
  }
  if (out.empty()) out.push_back({t0, joints_at(g, t0)});
  return out;
}

core::JointAngles RigSim::interpolate(const std::vector<JointSample>& h, double t) {
  return interpolate_samples(h, t);
}

namespace {

// The zoom of a joint history (time-sorted, not empty) at t, linear between samples.
template <typename Samples>
double zoom_in_history(const Samples& h, double t) {
  if (t <= h.front().t_s) return h.front().zoom;
  if (t >= h.back().t_s) return h.back().zoom;
  auto it = std::lower_bound(h.begin(), h.end(), t,
                             [](const JointSample& s, double v) { return s.t_s < v; });
  const JointSample& b = *it;
  const JointSample& a = *(it - 1);
  const double w = (t - a.t_s) / std::max(b.t_s - a.t_s, 1e-12);
  return a.zoom + w * (b.zoom - a.zoom);
}

}  // namespace

double RigSim::interpolate_zoom(const std::vector<JointSample>& h, double t) {
  return zoom_in_history(h, t);
}

const DriveDynamics* RigSim::zoom_drive(size_t camera) const {
  if (camera >= scenario_.cameras.size()) return nullptr;
  return joint_drive_[static_cast<size_t>(gi(scenario_.cameras[camera].gimbal))][2];
}

double RigSim::zoom_at(GimbalRole g, double t) const {
  const auto& h = history_[static_cast<size_t>(gi(g))];
  if (h.empty()) {
    const DriveDynamics* zoom = joint_drive_[static_cast<size_t>(gi(g))][2];
    return zoom ? zoom->true_position_rad() : initial_zoom_[static_cast<size_t>(gi(g))];
  }
  return zoom_in_history(h, t);
}

Eigen::Isometry3d RigSim::world_from_camera(GimbalRole g, double t) const {
  return kinematics(g).world_from_camera(joints_at(g, t));
}

void RigSim::render(size_t camera, double t_mid, std::uint64_t frame_index, std::uint8_t* out,
                    std::vector<TargetTruth>* truth) {
  const GimbalRole g = scenario_.cameras[camera].gimbal;
  if (zoom_drive(camera) != nullptr) renderers_[camera]->set_zoom(zoom_at(g, t_mid));
  renderers_[camera]->render([&](double t) { return world_from_camera(g, t); }, t_mid, frame_index,
                             out, truth);
}

}  // namespace ptz::sim
