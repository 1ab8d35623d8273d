// An Axis whose bus transactions run on a thread of their own, for request/response fieldbuses
// (Modbus) whose round trip would otherwise block the caller's control cycle.
//
//   control cycle                      worker thread (one per axis)
//   read()  -> newest sample (copy)    wakes on a new set-point or command, else every period:
//   write_position() / commands ->     commands in order, then the newest set-point, then read()
//
// Cyclic calls never wait for the bus. What the bus says comes back one cycle later: a failed
// write or command is returned by the next write_position() or command call, and read() returns
// the error of the newest read attempt (the state then keeps its last good value). A set-point the
// bus refused is written again every period until it goes through, a newer one replaces it or a
// command arrives; a failed command is not repeated (the caller sees its error and decides).
#pragma once

#include <array>
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "drivers/axis.hpp"

namespace ptz::drivers {

struct AsyncAxisOptions {
  double rate_hz = 250.0;     // reads per second while no set-point arrives
  int realtime_priority = 0;  // SCHED_FIFO priority of the worker (0: none)
  void check() const;         // throws std::invalid_argument naming the field
};

class AsyncAxis final : public Axis {
 public:
  AsyncAxis(std::unique_ptr<Axis> inner, const AsyncAxisOptions& options);
  ~AsyncAxis() override;
  AsyncAxis(const AsyncAxis&) = delete;
  AsyncAxis& operator=(const AsyncAxis&) = delete;

  const std::string& name() const override { return inner_->name(); }
  const AxisLimits& limits() const override { return inner_->limits(); }

  // Lifecycle, synchronous: activate() starts the worker once the drive is enabled (on a running
  // axis it stops the worker, runs the commands still queued, enables, and starts it again);
  // deactivate() stops it, then disables the drive.
  void configure() override;  // on a running axis: stops the worker first (activate() restarts it)
  void activate() override;
  void deactivate() override;

  CycleResult read(AxisState* state) override;
  CycleResult write_position(double position_rad) override;
  CycleResult set_mode(AxisMode mode) override;
  CycleResult home() override;
  CycleResult quick_stop() override;
  CycleResult fault_reset() override;

  // Whether the worker got the SCHED_FIFO priority it asked for (false when none was asked).
  bool realtime_granted() const { return realtime_granted_.load(); }

 private:
  enum class Command : std::uint8_t { kModeProfile, kModeCyclic, kModeHoming, kHome, kQuickStop, kFaultReset };
  CycleResult queue(Command command);
  std::vector<Command> stop_worker();  // joins the worker; returns the commands it had not run
  CycleResult take_error();  // the last failed write/command, once (mutex held)
  void run();
  CycleResult execute(Command command);

  std::unique_ptr<Axis> inner_;
  AsyncAxisOptions options_;
  std::thread worker_;
  std::atomic<bool> realtime_granted_{false};

  std::mutex mutex_;
  std::condition_variable wake_;
  bool running_ = false;
  bool stop_ = false;
  static constexpr size_t kMaxQueued = 8;  // commands between two worker cycles
  std::array<Command, kMaxQueued> commands_{};
  size_t queued_ = 0;
  std::optional<double> setpoint_;
  AxisState sample_;
  bool have_sample_ = false;
  CycleResult read_result_ = CycleResult::fail("no sample read yet");
  CycleResult write_error_;  // kOk when nothing failed since the caller last heard
};

}  // namespace ptz::drivers
