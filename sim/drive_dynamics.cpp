#include "sim/drive_dynamics.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>

namespace ptz::sim {
namespace {

constexpr int kMinEncoderBits = 8;
constexpr int kMaxEncoderBits = 40;
// The motor's peak acceleration relative to the largest profile/quick-stop ramp (servo headroom).
constexpr double kAccelHeadroom = 2.0;
// Velocity-loop bandwidth relative to the position loop's (cascade separation).
constexpr double kVelocityLoopRatio = 4.0;
// At rest within this many counts of the demand, the axis is held still (friction, no dither).
constexpr double kSettledCounts = 0.5;

void require(bool ok, const char* field, const char* reason) {
  if (!ok) {
    throw std::invalid_argument(std::string("DriveDynamicsOptions.") + field + ": " + reason);
  }
}

double sign(double x) { return x > 0.0 ? 1.0 : (x < 0.0 ? -1.0 : 0.0); }

// Moves `value` toward `goal` by at most `max_change`.
double approach(double value, double goal, double max_change) {
  return value + std::clamp(goal - value, -max_change, max_change);
}

}  // namespace

void DriveDynamicsOptions::check() const {
  require(std::isfinite(max_velocity_rad_s) && max_velocity_rad_s > 0, "max_velocity_rad_s",
          "must be > 0");
  require(std::isfinite(max_acceleration_rad_s2) && max_acceleration_rad_s2 > 0,
          "max_acceleration_rad_s2", "must be > 0");
  require(std::isfinite(quick_stop_deceleration_rad_s2) && quick_stop_deceleration_rad_s2 > 0,
          "quick_stop_deceleration_rad_s2", "must be > 0");
  require(encoder_bits >= kMinEncoderBits && encoder_bits <= kMaxEncoderBits, "encoder_bits",
          "must be in [8, 40]");
  require(std::isfinite(repeatability_rad) && repeatability_rad >= 0, "repeatability_rad",
          "must be >= 0");
  require(std::isfinite(servo_bandwidth_hz) && servo_bandwidth_hz > 0, "servo_bandwidth_hz",
          "must be > 0");
  require(std::isfinite(following_error_window_rad) && following_error_window_rad >= 0,
          "following_error_window_rad", "must be >= 0");
  require(std::isfinite(following_error_time_s) && following_error_time_s >= 0,
          "following_error_time_s", "must be >= 0");
  require(hard_min_rad < hard_max_rad, "hard_min_rad", "must be < hard_max_rad");
  require(initial_position_rad >= hard_min_rad && initial_position_rad <= hard_max_rad,
          "initial_position_rad", "must be within [hard_min_rad, hard_max_rad]");
  require(std::isfinite(internal_step_s) && internal_step_s > 0 && internal_step_s <= 0.01,
          "internal_step_s", "must be in (0, 0.01]");
}

const char* to_string(DriveFault fault) {
  switch (fault) {
    case DriveFault::kNone: return "none";
    case DriveFault::kFollowingError: return "following error";
    case DriveFault::kHardLimit: return "hard limit";
    case DriveFault::kInjected: return "injected fault";
  }
  return "invalid";
}

DriveDynamics::DriveDynamics(const DriveDynamicsOptions& options)
    : options_(options), rng_(options.seed) {
  options_.check();
  counts_per_rad_ = std::ldexp(1.0, options_.encoder_bits) / (2.0 * std::numbers::pi);
  pos_ = options_.initial_position_rad;
  demand_pos_ = pos_;
}

void DriveDynamics::set_enabled(bool enabled) {
  if (enabled && fault_ != DriveFault::kNone) return;  // a fault must be cleared first
  if (enabled != enabled_) {
    demand_pos_ = pos_;
    demand_vel_ = vel_;
    mode_ = Mode::kHold;
    cyclic_primed_ = false;
  }
  enabled_ = enabled;
}

bool DriveDynamics::count_command(double target_rad) {
  ++commands_;
  if (std::isfinite(target_rad)) last_command_rad_ = target_rad;
  return replay_;
}

void DriveDynamics::set_replay(bool on) {
  replay_ = on;
  if (on) replay_counts_ = encoder_counts();
}

void DriveDynamics::replay_sample(double encoder_rad, double velocity_rad_s) {
  replay_counts_ = std::llround(encoder_rad * counts_per_rad_);
  pos_ = static_cast<double>(replay_counts_) / counts_per_rad_ - offset_rad_;
  vel_ = velocity_rad_s;
  demand_pos_ = pos_;
  demand_vel_ = vel_;
}

void DriveDynamics::move_to(double target_rad, double velocity_rad_s,
                            double acceleration_rad_s2) {
  if (count_command(target_rad)) return;
  if (!enabled_ || mode_ == Mode::kQuickStop) return;
  const double noise = options_.repeatability_rad > 0.0
                           ? options_.repeatability_rad * normal_(rng_)
                           : 0.0;
  profile_target_ = target_rad - offset_rad_ + noise;
  profile_vel_ = (velocity_rad_s > 0.0 && velocity_rad_s <= options_.max_velocity_rad_s)
                     ? velocity_rad_s
                     : options_.max_velocity_rad_s;
  profile_acc_ = (acceleration_rad_s2 > 0.0 && acceleration_rad_s2 <= options_.max_acceleration_rad_s2)
                     ? acceleration_rad_s2
                     : options_.max_acceleration_rad_s2;
  mode_ = Mode::kProfile;
  cyclic_primed_ = false;
}

void DriveDynamics::set_cyclic_setpoint(double setpoint_rad, double period_s) {
  if (count_command(setpoint_rad)) return;
  if (!enabled_ || mode_ == Mode::kQuickStop || !(period_s > 0.0)) return;
  // Interpolate from wherever the demand is now to the new set-point over one period; the slope is
  // the velocity feed-forward.
  const double target = setpoint_rad - offset_rad_;
  cyclic_from_ = demand_pos_;
  cyclic_vel_ = (target - cyclic_from_) / period_s;
  cyclic_to_ = target;
  cyclic_period_ = period_s;
  cyclic_elapsed_ = 0.0;
  cyclic_primed_ = true;
  mode_ = Mode::kCyclic;
}

void DriveDynamics::halt() {
  if (replay_) return;
  if (mode_ == Mode::kQuickStop) return;
  mode_ = Mode::kHold;
  demand_vel_ = 0.0;
  cyclic_primed_ = false;
}

void DriveDynamics::quick_stop() {
  if (count_command(std::numeric_limits<double>::quiet_NaN())) return;
  if (mode_ != Mode::kQuickStop) {
    // Ramp down from the actual motion so the stop is as short as the drive allows.
    demand_pos_ = pos_;
    demand_vel_ = vel_;
  }
  mode_ = Mode::kQuickStop;
  cyclic_primed_ = false;
}

void DriveDynamics::set_encoder_position(double position_rad) { offset_rad_ = position_rad - pos_; }

void DriveDynamics::set_following_error_window(double window_rad, double time_s) {
  DriveDynamicsOptions o = options_;
  o.following_error_window_rad = window_rad;
  o.following_error_time_s = time_s;
  o.check();
  options_ = o;
}

void DriveDynamics::clear_fault() {
  fault_ = DriveFault::kNone;
  following_error_time_ = 0.0;
  if (mode_ == Mode::kQuickStop && vel_ == 0.0) mode_ = Mode::kHold;
}

void DriveDynamics::latch_fault(DriveFault fault) {
  if (fault_ == DriveFault::kNone) fault_ = fault;
  quick_stop();
}

std::int64_t DriveDynamics::encoder_counts() const {
  if (replay_) return replay_counts_;
  return static_cast<std::int64_t>(std::floor((pos_ + offset_rad_) * counts_per_rad_));
}

double DriveDynamics::measured_position_rad() const {
  return static_cast<double>(encoder_counts()) / counts_per_rad_;
}

bool DriveDynamics::target_reached() const {
  const double still = options_.max_acceleration_rad_s2 * options_.internal_step_s;
  if (replay_) return std::abs(vel_) < still;
  switch (mode_) {
    case Mode::kProfile:
      return demand_pos_ == profile_target_ && demand_vel_ == 0.0 && std::abs(vel_) < still &&
             std::abs(pos_ - demand_pos_) < 1.0 / counts_per_rad_;
    case Mode::kQuickStop:
    case Mode::kHold: return demand_vel_ == 0.0 && std::abs(vel_) < still;
    case Mode::kCyclic: return false;
  }
  return false;
}

void DriveDynamics::step(double dt_s) {
  if (!(dt_s > 0.0)) return;
  if (replay_) {  // the recorded samples are the motion
    time_s_ += dt_s;
    return;
  }
  double left = dt_s;
  while (left > 0.0) {
    const double dt = std::min(left, options_.internal_step_s);
    substep(dt);
    left -= dt;
  }
}

void DriveDynamics::plan_profile(double dt) {
  const double remaining = profile_target_ - demand_pos_;
  if (std::abs(remaining) <= std::abs(demand_vel_) * dt + 1e-12 &&
      std::abs(demand_vel_) <= profile_acc_ * dt * 2.0 + 1e-9) {
    demand_pos_ = profile_target_;
    demand_vel_ = 0.0;
    return;
  }
  // Fastest velocity from which we can still stop at the target, capped at the profile velocity.
  const double wanted = sign(remaining) *
                        std::min(profile_vel_, std::sqrt(2.0 * profile_acc_ * std::abs(remaining)));
  demand_vel_ = approach(demand_vel_, wanted, profile_acc_ * dt);
  demand_pos_ += demand_vel_ * dt;
}

void DriveDynamics::plan_decelerate(double dt, double decel) {
  demand_vel_ = approach(demand_vel_, 0.0, decel * dt);
  demand_pos_ += demand_vel_ * dt;
}

void DriveDynamics::substep(double dt) {
  time_s_ += dt;
  if (!enabled_) {
    // Brake engaged: the axis stops where it is.
    vel_ = 0.0;
    demand_pos_ = pos_;
    demand_vel_ = 0.0;
    following_error_time_ = 0.0;
    return;
  }
  const double demand_vel_before = demand_vel_;
  switch (mode_) {
    case Mode::kHold: demand_vel_ = 0.0; break;
    case Mode::kProfile: plan_profile(dt); break;
    case Mode::kQuickStop:
      plan_decelerate(dt, options_.quick_stop_deceleration_rad_s2);
      break;
    case Mode::kCyclic:
      cyclic_elapsed_ += dt;
      if (cyclic_elapsed_ < cyclic_period_) {
        demand_pos_ = cyclic_from_ + (cyclic_to_ - cyclic_from_) * (cyclic_elapsed_ / cyclic_period_);
        demand_vel_ = cyclic_vel_;
      } else {
        demand_pos_ = cyclic_to_;
        demand_vel_ = 0.0;  // set-points stopped coming: hold the last one
      }
      break;
  }

  // Cascaded position/velocity loop with velocity and acceleration feed-forward, then the motor's
  // limits. The position loop's correction is capped by the speed from which the motor can still
  // brake to the demand, so a saturated motor does not overshoot.
  const double wn = 2.0 * std::numbers::pi * options_.servo_bandwidth_hz;
  const double motor_acc = kAccelHeadroom * std::max(options_.max_acceleration_rad_s2,
                                                     options_.quick_stop_deceleration_rad_s2);
  const double demand_acc = (demand_vel_ - demand_vel_before) / dt;
  const double error = demand_pos_ - pos_;
  const double correction =
      sign(error) * std::min(wn * std::abs(error), std::sqrt(motor_acc * std::abs(error)));
  const double vel_cmd = std::clamp(demand_vel_ + correction, -options_.max_velocity_rad_s,
                                    options_.max_velocity_rad_s);
  const double acc =
      std::clamp(demand_acc + kVelocityLoopRatio * wn * (vel_cmd - vel_), -motor_acc, motor_acc);
  vel_ = std::clamp(vel_ + acc * dt, -options_.max_velocity_rad_s, options_.max_velocity_rad_s);
  pos_ += vel_ * dt;

  if (pos_ < options_.hard_min_rad || pos_ > options_.hard_max_rad) {
    pos_ = std::clamp(pos_, options_.hard_min_rad, options_.hard_max_rad);
    vel_ = 0.0;
    demand_pos_ = pos_;
    demand_vel_ = 0.0;
    latch_fault(DriveFault::kHardLimit);
  }
  if (options_.following_error_window_rad > 0.0 && mode_ != Mode::kQuickStop) {
    if (std::abs(demand_pos_ - pos_) > options_.following_error_window_rad) {
      following_error_time_ += dt;
      if (following_error_time_ > options_.following_error_time_s) {
        latch_fault(DriveFault::kFollowingError);
      }
    } else {
      following_error_time_ = 0.0;
    }
  }
}

}  // namespace ptz::sim
