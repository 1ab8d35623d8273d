#include "sim/inprocess.hpp"

#include <atomic>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <stdexcept>
#include <thread>

namespace ptz::sim {
namespace {

using drivers::CycleResult;

drivers::DriveState drive_state(const DriveDynamics& d) {
  if (d.fault() != DriveFault::kNone) return drivers::DriveState::kFault;
  if (d.quick_stopping()) return drivers::DriveState::kQuickStop;
  return d.enabled() ? drivers::DriveState::kEnabled : drivers::DriveState::kDisabled;
}

// A frame of one camera rendered from a copy of its gimbal's joint history over the exposure (the
// poses RigSim::render would read from the live history at that point), hashed.
std::uint64_t render_from_history(RigSim& rig, size_t camera, std::uint64_t k, double t_mid,
                                  const std::vector<JointSample>& hist, std::vector<std::uint8_t>* buf,
                                  std::vector<TargetTruth>* truth) {
  const CameraSpec& spec = rig.scenario().cameras[camera];
  const core::GimbalKinematics& kin = rig.kinematics(spec.gimbal);
  buf->resize(static_cast<size_t>(spec.width) * static_cast<size_t>(spec.height));
  if (rig.zoom_drive(camera) != nullptr) rig.renderer(camera).set_zoom(RigSim::interpolate_zoom(hist, t_mid));
  rig.renderer(camera).render(
      [&](double t) { return kin.world_from_camera(RigSim::interpolate(hist, t)); }, t_mid, k,
      buf->data(), truth);
  return frame_hash(buf->data(), buf->size());
}

// One camera's renderer on its own thread: one frame in flight at a time.
class FrameWorker {
 public:
  FrameWorker(RigSim& rig, size_t camera) : rig_(&rig), camera_(camera), thread_([this] { loop(); }) {}
  ~FrameWorker() {
    {
      std::lock_guard lock(mutex_);
      stop_ = true;
    }
    wake_.notify_all();
    thread_.join();
  }
  void submit(std::uint64_t k, double t_mid, std::vector<JointSample> hist) {
    {
      std::lock_guard lock(mutex_);
      k_ = k;
      t_mid_ = t_mid;
      hist_ = std::move(hist);
      busy_ = true;
      done_.store(false);
    }
    wake_.notify_all();
  }
  bool done() const { return done_.load(std::memory_order_acquire); }
  // Blocks until the submitted frame is rendered; its hash.
  std::uint64_t wait() {
    std::unique_lock lock(mutex_);
    finished_.wait(lock, [this] { return !busy_; });
    return hash_;
  }

 private:
  void loop() {
    std::unique_lock lock(mutex_);
    while (true) {
      wake_.wait(lock, [this] { return stop_ || (busy_ && !rendering_); });
      if (stop_) return;
      rendering_ = true;
      const std::uint64_t k = k_;
      const double t_mid = t_mid_;
      lock.unlock();
      const std::uint64_t h = render_from_history(*rig_, camera_, k, t_mid, hist_, &buf_, &truth_);
      lock.lock();
      hash_ = h;
      rendering_ = false;
      busy_ = false;
      done_.store(true, std::memory_order_release);
      finished_.notify_all();
    }
  }
  RigSim* rig_;
  size_t camera_;
  std::mutex mutex_;
  std::condition_variable wake_, finished_;
  bool stop_ = false, busy_ = false, rendering_ = false;
  std::atomic<bool> done_{true};
  std::uint64_t k_ = 0, hash_ = 0;
  double t_mid_ = 0.0;
  std::vector<JointSample> hist_;
  std::vector<std::uint8_t> buf_;
  std::vector<TargetTruth> truth_;
  std::thread thread_;  // last: starts after the members above exist
};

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
    r.slave_zoom = sample_slave_zoom(*rig_, t_mid);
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

namespace {

// Slews each gimbal to the first target (run_virtual's autopilot step at time t).
void autopilot_step(RigSim& rig, double t, std::vector<ObjectState>* objects) {
  rig.advance_to(t);
  rig.world().objects_at(t, objects);
  if (objects->empty()) return;
  const Eigen::Vector3d aim = objects->front().centre_m;
  for (GimbalRole g : {GimbalRole::kMaster, GimbalRole::kSlave}) {
    DriveDynamics* pan = rig.drive(g, Joint::kPan);
    DriveDynamics* tilt = rig.drive(g, Joint::kTilt);
    const core::JointAngles now = rig.joints_at(g, t);
    const core::InverseResult r = rig.kinematics(g).point_at(aim, now);
    if (!r.ok()) continue;
    if (pan) pan->move_to(r.joints.pan_rad, 0.0, 0.0);
    if (tilt) tilt->move_to(r.joints.tilt_rad, 0.0, 0.0);
  }
}

void add_hash(VirtualRunResult* result, std::uint64_t* combined, std::uint64_t h) {
  result->frame_hashes.push_back(h);
  for (int b = 0; b < 8; ++b) {
    *combined ^= (h >> (8 * b)) & 0xFF;
    *combined *= 0x100000001B3ull;
  }
  ++result->frames;
}

constexpr std::uint64_t kFnvOffset = 0xCBF29CE484222325ull;

// run_virtual() with the cameras on their own threads (no truth): the same schedule, drive steps
// and autopilot calls as the serial loop, on this thread; frames hashed into the result in
// schedule order.
VirtualRunResult run_virtual_parallel(RigSim& rig, const VirtualRunOptions& options) {
  VirtualRunResult result;
  const Scenario& s = rig.scenario();
  const size_t n = s.cameras.size();
  if (options.autopilot) {
    for (const auto& d : s.drives) rig.drive(d.name)->set_enabled(true);
  }
  struct Pending {
    size_t camera;
    bool ready;
    std::uint64_t hash;
  };
  std::deque<Pending> pending;  // schedule order
  std::vector<std::unique_ptr<FrameWorker>> workers(n);  // destroyed (joined) first
  for (size_t i = 1; i < n; ++i) workers[i] = std::make_unique<FrameWorker>(rig, i);
  std::vector<std::uint64_t> next_frame(n, 0);
  std::uint64_t combined = kFnvOffset;
  // Hashes the frames at the front that are rendered (all of them, waiting, with `block`).
  auto flush = [&](bool block) {
    while (!pending.empty()) {
      Pending& p = pending.front();
      if (!p.ready) {
        if (!block && !workers[p.camera]->done()) return;
        p.hash = workers[p.camera]->wait();
      }
      add_hash(&result, &combined, p.hash);
      pending.pop_front();
    }
  };
  std::vector<std::uint8_t> buf;
  std::vector<TargetTruth> truth;
  std::vector<ObjectState> objects;
  double next_autopilot = 0.0;
  while (true) {
    size_t best = 0;
    for (size_t i = 1; i < n; ++i) {
      if (frame_mid_time(s.cameras[i], next_frame[i]) < frame_mid_time(s.cameras[best], next_frame[best])) {
        best = i;
      }
    }
    const CameraSpec& spec = s.cameras[best];
    const double t = frame_mid_time(spec, next_frame[best]);
    if (t > options.duration_s) break;
    while (options.autopilot && next_autopilot <= t) {
      autopilot_step(rig, next_autopilot, &objects);
      next_autopilot += kAutopilotPeriodS;
    }
    // As InProcessCamera::take_latest: the clock to the end of the exposure, then the frame.
    rig.advance_to(t + 0.5 * spec.exposure_s);
    std::vector<JointSample> hist =
        rig.history(spec.gimbal, t - 0.5 * spec.exposure_s, t + 0.5 * spec.exposure_s);
    const std::uint64_t k = next_frame[best]++;
    if (best == 0) {
      const std::uint64_t h = render_from_history(rig, 0, k, t, hist, &buf, &truth);
      pending.push_back({0, true, h});
    } else {
      // An unready entry is always its worker's current frame: resolve this camera's previous
      // one before the worker takes the next.
      for (Pending& p : pending) {
        if (p.camera == best && !p.ready) {
          p.hash = workers[best]->wait();
          p.ready = true;
        }
      }
      pending.push_back({best, false, 0});
      workers[best]->submit(k, t, std::move(hist));
    }
    flush(false);
  }
  flush(true);
  result.combined_hash = combined;
  result.sim_time_s = rig.time();
  return result;
}

}  // namespace

VirtualRunResult run_virtual(RigSim& rig, const VirtualRunOptions& options) {
  if (options.parallel_cameras && !options.truth && rig.camera_count() > 1) {
    return run_virtual_parallel(rig, options);
  }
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
  std::uint64_t combined = kFnvOffset;
  while (true) {
    size_t best = 0;
    for (size_t i = 1; i < cams.size(); ++i) {
      if (cams[i]->next_frame_time() < cams[best]->next_frame_time()) best = i;
    }
    const double t = cams[best]->next_frame_time();
    if (t > options.duration_s) break;
    while (options.autopilot && next_autopilot <= t) {
      autopilot_step(rig, next_autopilot, &objects);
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
    add_hash(&result, &combined, frame_hash(frame.data.data(), frame.data.size()));
  }
  result.combined_hash = combined;
  result.sim_time_s = rig.time();
  return result;
}

}  // namespace ptz::sim
