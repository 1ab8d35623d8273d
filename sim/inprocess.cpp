#include "sim/inprocess.hpp"

#include <cmath>
#include <stdexcept>

namespace ptz::sim {
namespace {

using drivers::CycleResult;

drivers::DriveState drive_state(const DriveDynamics& d) {
  if (d.fault() != DriveFault::kNone) return drivers::DriveState::kFault;
  if (d.quick_stopping()) return drivers::DriveState::kQuickStop;
  return d.enabled() ? drivers::DriveState::kEnabled : drivers::DriveState::kDisabled;
}

}  // namespace

double frame_mid_time(const CameraSpec& spec, std::uint64_t k) {
  return static_cast<double>(k) / spec.frame_rate_hz + 0.5 * spec.exposure_s;
}

InProcessCamera::InProcessCamera(RigSim& rig, const std::string& camera_name, TruthWriter* truth)
    : rig_(&rig), name_(camera_name), truth_(truth) {}

void InProcessCamera::configure() {
  index_ = rig_->camera_index(name_);
  if (index_ < 0) throw std::runtime_error("in-process camera " + name_ + ": not in the scenario");
}

double InProcessCamera::next_frame_time() const {
  return frame_mid_time(rig_->scenario().cameras[static_cast<size_t>(index_)], next_frame_);
}

CycleResult InProcessCamera::take_latest(drivers::Frame* frame, drivers::TimeNs) {
  if (index_ < 0) return CycleResult::fail(name_ + ": not configured");
  if (!active_) return CycleResult::fail(name_ + ": not streaming");
  const CameraSpec& spec = rig_->scenario().cameras[static_cast<size_t>(index_)];
  const double t_mid = frame_mid_time(spec, next_frame_);
  std::lock_guard lock(rig_->mutex());
  rig_->advance_to(t_mid + 0.5 * spec.exposure_s);
  frame->data.resize(static_cast<size_t>(spec.width) * static_cast<size_t>(spec.height));
  rig_->render(static_cast<size_t>(index_), t_mid, next_frame_, frame->data.data(), &truth_targets_);
  frame->frame_id = next_frame_;
  frame->width = spec.width;
  frame->height = spec.height;
  frame->format = spec.pixel_format;
  frame->status = drivers::FrameStatus::kComplete;
  frame->exposure_mid_ns = virtual_ns(t_mid);
  frame->device_timestamp_ns = virtual_ns(t_mid - 0.5 * spec.exposure_s);
  frame->received_ns = virtual_ns(rig_->time());
  if (truth_) {
    FrameTruthRecord r;
    r.camera = name_;
    r.frame_index = r.frame_id = next_frame_;
    r.t_mid_s = t_mid;
    r.exposure_mid_ns = frame->exposure_mid_ns;
    r.exposure_s = spec.exposure_s;
    r.hash = frame_hash(frame->data.data(), frame->data.size());
    r.targets = truth_targets_;
    r.gimbal_joints = sample_gimbal_joints(*rig_, t_mid);  // under rig_->mutex() (held above)
    truth_->write_frame(r, *rig_);
  }
  ++next_frame_;
  ++counters_.completed;
  ++counters_.delivered;
  return CycleResult::ok();
}

InProcessAxis::InProcessAxis(RigSim& rig, const std::string& drive_name, double cycle_period_s)
    : rig_(&rig), name_(drive_name), period_s_(cycle_period_s) {}

void InProcessAxis::configure() {
  drive_ = rig_->drive(name_);
  const DriveSpec* spec = rig_->scenario().drive(name_);
  if (!drive_ || !spec) throw std::runtime_error("in-process axis " + name_ + ": not in the scenario");
  limits_.min_rad = spec->min_rad;
  limits_.max_rad = spec->max_rad;
  limits_.max_velocity_rad_s = spec->max_velocity_rad_s;
  limits_.max_acceleration_rad_s2 = spec->max_acceleration_rad_s2;
}

void InProcessAxis::activate() {
  if (!drive_) throw std::runtime_error("in-process axis " + name_ + ": not configured");
  std::lock_guard lock(rig_->mutex());
  drive_->set_enabled(true);
}

void InProcessAxis::deactivate() {
  if (!drive_) return;
  std::lock_guard lock(rig_->mutex());
  drive_->set_enabled(false);
}

CycleResult InProcessAxis::read(drivers::AxisState* state) {
  if (!drive_) return CycleResult::fail(name_ + ": not configured");
  std::lock_guard lock(rig_->mutex());
  state->position_rad = drive_->measured_position_rad();
  state->velocity_rad_s = drive_->velocity_rad_s();
  state->measured_at_ns = virtual_ns(rig_->time());
  state->drive_state = drive_state(*drive_);
  state->error_code = drive_->fault() == DriveFault::kNone ? 0 : static_cast<std::uint32_t>(drive_->fault());
  state->error_text = drive_->fault() == DriveFault::kNone ? "" : to_string(drive_->fault());
  if (state->drive_state == drivers::DriveState::kFault) {
    return CycleResult::deactivate(name_ + ": drive fault " + state->error_text);
  }
  return CycleResult::ok();
}

CycleResult InProcessAxis::write_position(double p) {
  if (!drive_) return CycleResult::fail(name_ + ": not configured");
  if (!std::isfinite(p) || p < limits_.min_rad || p > limits_.max_rad) {
    return CycleResult::fail(name_ + ": set-point outside the soft limits");
  }
  std::lock_guard lock(rig_->mutex());
  if (drive_->fault() != DriveFault::kNone) return CycleResult::deactivate(name_ + ": in fault");
  if (mode_ == drivers::AxisMode::kCyclicSynchronousPosition) {
    drive_->set_cyclic_setpoint(p, period_s_);
  } else {
    drive_->move_to(p, 0.0, 0.0);
  }
  return CycleResult::ok();
}

CycleResult InProcessAxis::set_mode(drivers::AxisMode mode) {
  mode_ = mode;
  return CycleResult::ok();
}

CycleResult InProcessAxis::home() {
  if (!drive_) return CycleResult::fail(name_ + ": not configured");
  std::lock_guard lock(rig_->mutex());
  drive_->set_encoder_position(drive_->measured_position_rad());  // home at the current position
  return CycleResult::ok();
}

CycleResult InProcessAxis::quick_stop() {
  if (!drive_) return CycleResult::fail(name_ + ": not configured");
  std::lock_guard lock(rig_->mutex());
  drive_->quick_stop();
  return CycleResult::ok();
}

CycleResult InProcessAxis::fault_reset() {
  if (!drive_) return CycleResult::fail(name_ + ": not configured");
  std::lock_guard lock(rig_->mutex());
  drive_->clear_fault();
  return CycleResult::ok();
}

VirtualRunResult run_virtual(RigSim& rig, const VirtualRunOptions& options) {
  VirtualRunResult result;
  const Scenario& s = rig.scenario();
  std::vector<std::unique_ptr<InProcessCamera>> cams;
  for (const auto& c : s.cameras) {
    cams.push_back(std::make_unique<InProcessCamera>(rig, c.name, options.truth));
    cams.back()->configure();
    cams.back()->activate();
  }
  if (options.autopilot) {
    for (const auto& d : s.drives) rig.drive(d.name)->set_enabled(true);
  }
  drivers::Frame frame;
  double next_autopilot = 0.0, next_drive_sample = 0.0;
  std::vector<ObjectState> objects;
  std::uint64_t combined = 0xCBF29CE484222325ull;
  while (true) {
    size_t best = 0;
    for (size_t i = 1; i < cams.size(); ++i) {
      if (cams[i]->next_frame_time() < cams[best]->next_frame_time()) best = i;
    }
    const double t = cams[best]->next_frame_time();
    if (t > options.duration_s) break;
    while (options.autopilot && next_autopilot <= t) {
      rig.advance_to(next_autopilot);
      rig.world().objects_at(next_autopilot, &objects);
      if (!objects.empty()) {
        const Eigen::Vector3d aim = objects.front().centre_m;
        for (GimbalRole g : {GimbalRole::kMaster, GimbalRole::kSlave}) {
          DriveDynamics* pan = rig.drive(g, Joint::kPan);
          DriveDynamics* tilt = rig.drive(g, Joint::kTilt);
          const core::JointAngles now = rig.joints_at(g, next_autopilot);
          const core::InverseResult r = rig.kinematics(g).point_at(aim, now);
          if (!r.ok()) continue;
          if (pan) pan->move_to(r.joints.pan_rad, 0.0, 0.0);
          if (tilt) tilt->move_to(r.joints.tilt_rad, 0.0, 0.0);
        }
      }
      next_autopilot += kAutopilotPeriodS;
    }
    while (options.truth && next_drive_sample <= t) {
      rig.advance_to(next_drive_sample);
      for (const auto& d : s.drives) {
        const DriveDynamics* dd = rig.drive(d.name);
        options.truth->write_drive(d.name, rig.time(), dd->true_position_rad(),
                                   dd->measured_position_rad(), dd->velocity_rad_s());
      }
      next_drive_sample += options.drive_sample_period_s;
    }
    cams[best]->take_latest(&frame, 0);
    const std::uint64_t h = frame_hash(frame.data.data(), frame.data.size());
    result.frame_hashes.push_back(h);
    for (int b = 0; b < 8; ++b) {
      combined ^= (h >> (8 * b)) & 0xFF;
      combined *= 0x100000001B3ull;
    }
    ++result.frames;
  }
  result.combined_hash = combined;
  result.sim_time_s = rig.time();
  return result;
}

}  // namespace ptz::sim
