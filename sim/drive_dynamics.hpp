// Dynamics of one simulated servo axis (motor + position loop + encoder), shared by the simulated
// CiA 402 and Modbus drives. Pure model: no I/O, no threads, no clock; the owner calls step(dt).
//
// Model. A demand trajectory (position p_d, velocity v_d) is produced by one of:
//   - profile moves: a drive-side trapezoidal planner to a target, limited by the profile velocity
//     and acceleration (themselves clamped to the axis limits);
//   - cyclic set-points: the latest set-point, linearly interpolated over the set-point period
//     (CiA 402 interpolated position), with velocity feed-forward from consecutive set-points;
//   - quick stop: the demand decelerates at the quick-stop deceleration to rest and holds.
// The mechanical position p follows the demand through a critically damped position loop of
// bandwidth `servo_bandwidth_hz` with velocity feed-forward, its acceleration and velocity clamped to
// the axis limits. Following error = p_d - p. The encoder reports p + offset quantised to
// 2^encoder_bits counts per revolution. Repeatability: every profile move lands at target + e, with
// e ~ N(0, repeatability_rad) drawn per move (seeded, deterministic). Faults: a following error
// beyond the window for longer than the window time, a hard-limit overrun, or an injected fault
// stop the axis (demand decelerates at the quick-stop deceleration) and latch until clear_fault().
#pragma once

#include <cstdint>
#include <limits>
#include <random>
#include <string>

namespace ptz::sim {

struct DriveDynamicsOptions {
  double max_velocity_rad_s = 1.5;
  double max_acceleration_rad_s2 = 6.0;
  double quick_stop_deceleration_rad_s2 = 12.0;
  int encoder_bits = 20;                    // counts per revolution = 2^bits
  double repeatability_rad = 0.0;           // 1 sigma landing error per profile move
  double servo_bandwidth_hz = 25.0;         // position-loop natural frequency
  double following_error_window_rad = 0.05; // 0 disables the following-error fault
  double following_error_time_s = 0.05;     // error must persist this long to fault
  double hard_min_rad = -1e9, hard_max_rad = 1e9;  // mechanical travel (fault when passed)
  double initial_position_rad = 0.0;        // true mechanical position at power-up
  double internal_step_s = 0.0005;          // integration step; step(dt) subdivides
  std::uint64_t seed = 1;
  // Throws std::invalid_argument naming the field when a value is out of range.
  void check() const;
};

enum class DriveFault : std::uint8_t {
  kNone,
  kFollowingError,
  kHardLimit,
  kInjected,  // e.g. over-current / amplifier fault injected by a scenario
};
const char* to_string(DriveFault fault);

class DriveDynamics {
 public:
  explicit DriveDynamics(const DriveDynamicsOptions& options);

  const DriveDynamicsOptions& options() const { return options_; }

  // Power stage. Disabled: demand tracks the actual position (no motion is commanded).
  void set_enabled(bool enabled);
  bool enabled() const { return enabled_; }

  // Profile move to an encoder-frame target (rad, as reported by measured_position_rad()), with
  // the given profile velocity/acceleration (<= 0 or above the limits: the limits are used).
  void move_to(double target_rad, double velocity_rad_s, double acceleration_rad_s2);
  // Cyclic set-point (encoder frame) with the period over which it is interpolated.
  void set_cyclic_setpoint(double setpoint_rad, double period_s);
  // Hold the current demand (abort a move without quick-stop deceleration).
  void halt();
  void quick_stop();
  bool quick_stopping() const { return mode_ == Mode::kQuickStop; }

  // Advance the model by dt seconds (any dt >= 0; subdivided internally).
  void step(double dt_s);

  // Homing: make the encoder read `position_rad` at the current mechanical position.
  void set_encoder_position(double position_rad);

  // Reconfiguration by the drive's parameters (e.g. CiA 402 0x6065/0x6066); values are checked.
  void set_following_error_window(double window_rad, double time_s);

  void inject_fault() { latch_fault(DriveFault::kInjected); }
  void clear_fault();
  DriveFault fault() const { return fault_; }

  // Encoder-frame values (what a drive reports).
  std::int64_t encoder_counts() const;
  double measured_position_rad() const;  // quantised
  double counts_per_rad() const { return counts_per_rad_; }
  double demand_position_rad() const { return demand_pos_ + offset_rad_; }
  double following_error_rad() const { return demand_pos_ - pos_; }
  double velocity_rad_s() const { return vel_; }
  // True once a profile move or quick stop has come to rest at its goal.
  bool target_reached() const;

  // Replay (ptztrack-sim --replay): the drive reports recorded samples (replay_sample: the encoder
  // reads exactly those counts, the velocity that value) whatever it is commanded; commands are
  // accepted and counted (commands(), last_command_rad()) but move nothing, step() only keeps time.
  void set_replay(bool on);
  bool replaying() const { return replay_; }
  void replay_sample(double encoder_rad, double velocity_rad_s);
  std::uint64_t commands() const { return commands_; }
  double last_command_rad() const { return last_command_rad_; }  // encoder frame; NaN: none yet

  // Mechanical (true) values for ground truth.
  double true_position_rad() const { return pos_; }
  double time_s() const { return time_s_; }

 private:
  enum class Mode : std::uint8_t { kHold, kProfile, kCyclic, kQuickStop };
  void substep(double dt);
  void plan_profile(double dt);
  void plan_decelerate(double dt, double decel);
  void latch_fault(DriveFault fault);

  DriveDynamicsOptions options_;
  double counts_per_rad_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> normal_{0.0, 1.0};

  bool enabled_ = false;
  Mode mode_ = Mode::kHold;
  DriveFault fault_ = DriveFault::kNone;
  double time_s_ = 0.0;
  // Mechanical state.
  double pos_ = 0.0, vel_ = 0.0;
  // Demand (mechanical frame).
  double demand_pos_ = 0.0, demand_vel_ = 0.0;
  // Profile move (mechanical frame).
  double profile_target_ = 0.0, profile_vel_ = 0.0, profile_acc_ = 0.0;
  // Cyclic interpolation (mechanical frame).
  double cyclic_from_ = 0.0, cyclic_to_ = 0.0, cyclic_period_ = 0.0, cyclic_elapsed_ = 0.0;
  double cyclic_vel_ = 0.0;
  bool cyclic_primed_ = false;
  double offset_rad_ = 0.0;  // encoder frame = mechanical + offset
  bool replay_ = false;
  std::int64_t replay_counts_ = 0;
  std::uint64_t commands_ = 0;
  double last_command_rad_ = std::numeric_limits<double>::quiet_NaN();
  bool count_command(double target_rad);  // true when replaying: the command is ignored
  double following_error_time_ = 0.0;
};

}  // namespace ptz::sim
