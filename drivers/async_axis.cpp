#include "drivers/async_axis.hpp"

#include <chrono>
#include <cmath>
#include <stdexcept>

#include "drivers/realtime.hpp"

namespace ptz::drivers {

void AsyncAxisOptions::check() const {
  if (!(rate_hz >= 1.0 && rate_hz <= 10000.0)) {
    throw std::invalid_argument("AsyncAxisOptions.rate_hz: must be in [1, 10000]");
  }
  if (realtime_priority < 0 || realtime_priority > 99) {
    throw std::invalid_argument("AsyncAxisOptions.realtime_priority: must be in [0, 99]");
  }
}

AsyncAxis::AsyncAxis(std::unique_ptr<Axis> inner, const AsyncAxisOptions& options)
    : inner_(std::move(inner)), options_(options) {
  if (!inner_) throw std::invalid_argument("AsyncAxis: no axis to drive");
  options_.check();
}

AsyncAxis::~AsyncAxis() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  if (worker_.joinable()) worker_.join();
}

void AsyncAxis::configure() {
  // Configuring again an axis its driver gave up (the daemon's drive recovery): the worker stops
  // first, so that one thread at a time talks to the inner axis; activate() starts it again. The
  // commands it had not run yet are moot: the drive is set up anew.
  (void)stop_worker();
  inner_->configure();
}

void AsyncAxis::activate() {
  // Enabling again a running axis (after a quick stop or a fault reset): the worker stops first,
  // so that one thread at a time talks to the inner axis, and the commands it had not run yet
  // (the fault reset) run here, in order.
  const std::vector<Command> pending = stop_worker();
  for (const Command c : pending) {
    const CycleResult r = execute(c);
    if (!r.is_ok()) throw std::runtime_error("axis '" + name() + "': activate: " + r.error);
  }
  inner_->activate();
  AxisState first;
  const CycleResult r = inner_->read(&first);
  std::lock_guard lock(mutex_);
  // A bus error of the run before (a set-point refused while the drive was not answering) is not
  // this run's: the next call must not report it.
  write_error_ = CycleResult::ok();
  read_result_ = r;
  if (r.is_ok()) {
    sample_ = first;
    have_sample_ = true;
  }
  running_ = true;
  stop_ = false;
  worker_ = std::thread([this] { run(); });
}

std::vector<AsyncAxis::Command> AsyncAxis::stop_worker() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  if (worker_.joinable()) worker_.join();
  std::lock_guard lock(mutex_);
  std::vector<Command> pending(commands_.begin(),
                               commands_.begin() + static_cast<std::ptrdiff_t>(queued_));
  running_ = false;
  queued_ = 0;
  setpoint_.reset();
  return pending;
}

void AsyncAxis::deactivate() {
  (void)stop_worker();  // commands not run yet are moot: the drive is disabled
  inner_->deactivate();
}

CycleResult AsyncAxis::read(AxisState* state) {
  std::lock_guard lock(mutex_);
  if (have_sample_ && state != nullptr) *state = sample_;
  return read_result_;
}

CycleResult AsyncAxis::take_error() {
  CycleResult r = std::move(write_error_);
  write_error_ = CycleResult::ok();
  return r;
}

CycleResult AsyncAxis::write_position(double position_rad) {
  const AxisLimits& l = inner_->limits();
  if (!std::isfinite(position_rad) || position_rad < l.min_rad || position_rad > l.max_rad) {
    return CycleResult::fail("axis '" + name() + "': set-point " + std::to_string(position_rad) +
                             " outside the soft limits [" + std::to_string(l.min_rad) + ", " +
                             std::to_string(l.max_rad) + "]");
  }
  CycleResult previous;
  {
    std::lock_guard lock(mutex_);
    if (!running_) return CycleResult::fail("axis '" + name() + "': write_position while not active");
    setpoint_ = position_rad;
    previous = take_error();
  }
  wake_.notify_one();
  return previous;
}

CycleResult AsyncAxis::queue(Command command) {
  CycleResult previous;
  {
    std::lock_guard lock(mutex_);
    if (!running_) return CycleResult::fail("axis '" + name() + "': command while not active");
    if (queued_ == kMaxQueued) {
      return CycleResult::fail("axis '" + name() + "': " + std::to_string(kMaxQueued) +
                               " commands already waiting for the bus");
    }
    commands_[queued_++] = command;
    // A set-point queued before a mode change or a stop belongs to the old mode: drop it.
    setpoint_.reset();
    previous = take_error();
  }
  wake_.notify_one();
  return previous;
}

CycleResult AsyncAxis::set_mode(AxisMode mode) {
  switch (mode) {
    case AxisMode::kProfilePosition: return queue(Command::kModeProfile);
    case AxisMode::kCyclicSynchronousPosition: return queue(Command::kModeCyclic);
    case AxisMode::kHoming: return queue(Command::kModeHoming);
  }
  return CycleResult::fail("axis '" + name() + "': unknown mode");
}
CycleResult AsyncAxis::home() { return queue(Command::kHome); }
CycleResult AsyncAxis::quick_stop() { return queue(Command::kQuickStop); }
CycleResult AsyncAxis::fault_reset() { return queue(Command::kFaultReset); }

CycleResult AsyncAxis::execute(Command command) {
  switch (command) {
    case Command::kModeProfile: return inner_->set_mode(AxisMode::kProfilePosition);
    case Command::kModeCyclic: return inner_->set_mode(AxisMode::kCyclicSynchronousPosition);
    case Command::kModeHoming: return inner_->set_mode(AxisMode::kHoming);
    case Command::kHome: return inner_->home();
    case Command::kQuickStop: return inner_->quick_stop();
    case Command::kFaultReset: return inner_->fault_reset();
  }
  return CycleResult::fail("unknown command");
}

void AsyncAxis::run() {
  if (options_.realtime_priority > 0) {
    realtime_granted_ = set_realtime_priority(options_.realtime_priority);
  }
  const auto period = std::chrono::nanoseconds(static_cast<std::int64_t>(1e9 / options_.rate_hz));
  std::array<Command, kMaxQueued> commands{};
  AxisState state;
  // A set-point the bus refused, written again after one period unless a newer set-point or a
  // command replaces it: a one-shot move (park, manual slew) is not lost to one dropped reply.
  std::optional<double> retry;
  for (;;) {
    size_t count = 0;
    std::optional<double> setpoint;
    {
      std::unique_lock lock(mutex_);
      wake_.wait_for(lock, period, [this] { return stop_ || queued_ > 0 || setpoint_.has_value(); });
      if (stop_) return;
      count = queued_;
      std::copy(commands_.begin(), commands_.begin() + static_cast<std::ptrdiff_t>(count),
                commands.begin());
      queued_ = 0;
      // A command (quick stop, mode change) cancels the retry of an older set-point.
      setpoint = setpoint_ ? setpoint_ : (count == 0 ? retry : std::nullopt);
      setpoint_.reset();
    }
    CycleResult failed;
    for (size_t i = 0; i < count; ++i) {
      CycleResult r = execute(commands[i]);
      if (!r.is_ok() && failed.is_ok()) failed = std::move(r);
    }
    retry.reset();
    if (setpoint) {
      CycleResult r = inner_->write_position(*setpoint);
      if (!r.is_ok()) {
        retry = setpoint;
        if (failed.is_ok()) failed = std::move(r);
      }
    }
    const CycleResult read = inner_->read(&state);
    std::lock_guard lock(mutex_);
    read_result_ = read;
    if (read.is_ok()) {
      sample_ = state;
      have_sample_ = true;
    }
    if (!failed.is_ok() && write_error_.is_ok()) write_error_ = std::move(failed);
  }
}

}  // namespace ptz::drivers
