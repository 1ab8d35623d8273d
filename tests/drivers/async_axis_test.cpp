// AsyncAxis: the caller's cycle never waits for the bus; commands reach the axis in order before
// the newest set-point; the bus's errors come back on the next call.
#include "drivers/async_axis.hpp"

#include <gtest/gtest.h>

#include <algorithm>

#include <chrono>
#include <cmath>
#include <condition_variable>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace ptz::drivers {
namespace {

using namespace std::chrono_literals;

// An axis that records what reached it, and whose bus can be held (a stalled request/response).
class RecordingAxis final : public Axis {
 public:
  const std::string& name() const override { return name_; }
  const AxisLimits& limits() const override { return limits_; }
  void configure() override { log("configure"); }
  void activate() override { log("activate"); }
  void deactivate() override { log("deactivate"); }
  CycleResult read(AxisState* state) override {
    wait_while_held();
    std::lock_guard lock(mutex_);
    ++reads_;
    if (fail_reads_) return CycleResult::fail("bus: no reply");
    state->position_rad = position_;
    state->measured_at_ns = reads_;
    state->drive_state = DriveState::kEnabled;
    return CycleResult::ok();
  }
  CycleResult write_position(double p) override {
    wait_while_held();
    std::lock_guard lock(mutex_);
    calls_.push_back("write " + std::to_string(p));
    if (fail_writes_) return CycleResult::fail("bus: exception 4 at position_command");
    position_ = p;
    cv_.notify_all();
    return CycleResult::ok();
  }
  CycleResult set_mode(AxisMode m) override {
    log(m == AxisMode::kProfilePosition ? "mode pp" : m == AxisMode::kHoming ? "mode homing" : "mode csp");
    return CycleResult::ok();
  }
  CycleResult home() override { log("home"); return CycleResult::ok(); }
  CycleResult quick_stop() override { log("quick_stop"); return CycleResult::ok(); }
  CycleResult fault_reset() override { log("fault_reset"); return CycleResult::ok(); }

  void hold(bool held) {
    std::lock_guard lock(mutex_);
    held_ = held;
    cv_.notify_all();
  }
  bool wait_for_position(double p) {
    std::unique_lock lock(mutex_);
    return cv_.wait_for(lock, 5s, [&] { return position_ == p; });
  }
  bool wait_for_reads(int n) {
    std::unique_lock lock(mutex_);
    return cv_.wait_for(lock, 5s, [&] { return reads_ >= n; });
  }
  std::vector<std::string> calls() {
    std::lock_guard lock(mutex_);
    return calls_;
  }
  void fail_writes(bool f) { std::lock_guard lock(mutex_); fail_writes_ = f; }
  void fail_reads(bool f) { std::lock_guard lock(mutex_); fail_reads_ = f; }
  bool waiting_in_bus() { std::lock_guard lock(mutex_); return waiting_; }
  int reads() {
    std::lock_guard lock(mutex_);
    return reads_;
  }

 private:
  void log(const std::string& what) {
    std::lock_guard lock(mutex_);
    calls_.push_back(what);
    cv_.notify_all();
  }
  void wait_while_held() {
    std::unique_lock lock(mutex_);
    waiting_ = held_;
    cv_.notify_all();
    cv_.wait_for(lock, 10s, [&] { return !held_; });  // bounded: a broken test fails, not hangs
    waiting_ = false;
    ++bus_calls_;
    cv_.notify_all();
  }

  std::string name_ = "slave.pan";
  AxisLimits limits_{-1.0, 1.0, 1.0, 1.0};
  std::mutex mutex_;
  std::condition_variable cv_;
  std::vector<std::string> calls_;
  double position_ = 0.0;
  int reads_ = 0, bus_calls_ = 0;
  bool held_ = false, waiting_ = false, fail_writes_ = false, fail_reads_ = false;
};

struct Fixture {
  RecordingAxis* bus;
  std::unique_ptr<AsyncAxis> axis;
  Fixture() {
    auto inner = std::make_unique<RecordingAxis>();
    bus = inner.get();
    AsyncAxisOptions o;
    o.rate_hz = 200.0;
    axis = std::make_unique<AsyncAxis>(std::move(inner), o);
  }
};

TEST(AsyncAxis, RejectsBadOptionsAndNoAxis) {
  AsyncAxisOptions o;
  o.rate_hz = 0.0;
  EXPECT_THROW(o.check(), std::invalid_argument);
  o.rate_hz = 100.0;
  o.realtime_priority = 120;
  EXPECT_THROW(o.check(), std::invalid_argument);
  EXPECT_THROW(AsyncAxis(nullptr, AsyncAxisOptions{}), std::invalid_argument);
}

TEST(AsyncAxis, RefusesCyclicCallsBeforeActivateAndSetPointsOutsideLimits) {
  Fixture f;
  f.axis->configure();
  EXPECT_FALSE(f.axis->write_position(0.1).is_ok());
  EXPECT_FALSE(f.axis->quick_stop().is_ok());
  f.axis->activate();
  const CycleResult outside = f.axis->write_position(1.5);
  EXPECT_FALSE(outside.is_ok());
  EXPECT_NE(outside.error.find("slave.pan"), std::string::npos) << outside.error;
  EXPECT_FALSE(f.axis->write_position(std::nan("")).is_ok());
}

TEST(AsyncAxis, SetPointReachesTheAxisAndReadReturnsTheNewestSample) {
  Fixture f;
  f.axis->configure();
  f.axis->activate();
  AxisState s;
  ASSERT_TRUE(f.axis->read(&s).is_ok()) << "activate() reads a first sample";
  ASSERT_TRUE(f.axis->write_position(0.25).is_ok());
  ASSERT_TRUE(f.bus->wait_for_position(0.25));
  // The worker keeps reading; a sample after the write shows the new position.
  bool seen = false;
  for (int i = 0; i < 500 && !seen; ++i) {
    ASSERT_TRUE(f.axis->read(&s).is_ok());
    seen = s.position_rad == 0.25;
    std::this_thread::sleep_for(2ms);
  }
  EXPECT_TRUE(seen);
}

TEST(AsyncAxis, CallerDoesNotWaitWhileTheBusIsStalled) {
  Fixture f;
  f.axis->configure();
  f.axis->activate();
  AxisState before;
  ASSERT_TRUE(f.axis->read(&before).is_ok());
  f.bus->hold(true);
  ASSERT_TRUE(f.axis->write_position(0.5).is_ok());
  // Wait until the worker is inside the stalled transaction, then call from "the cycle".
  for (int i = 0; i < 1000 && !f.bus->waiting_in_bus(); ++i) std::this_thread::sleep_for(1ms);
  ASSERT_TRUE(f.bus->waiting_in_bus());
  AxisState during;
  EXPECT_TRUE(f.axis->read(&during).is_ok());  // returns at once with the last good sample
  EXPECT_TRUE(f.axis->write_position(0.6).is_ok());
  EXPECT_TRUE(f.bus->waiting_in_bus()) << "the calls above returned while the bus was still held";
  f.bus->hold(false);
  EXPECT_TRUE(f.bus->wait_for_position(0.6)) << "the newest set-point is sent after the stall";
}

TEST(AsyncAxis, CommandsGoInOrderBeforeTheNewestSetPoint) {
  Fixture f;
  f.axis->configure();
  f.axis->activate();
  f.bus->hold(true);
  for (int i = 0; i < 1000 && !f.bus->waiting_in_bus(); ++i) std::this_thread::sleep_for(1ms);
  ASSERT_TRUE(f.axis->set_mode(AxisMode::kProfilePosition).is_ok());
  ASSERT_TRUE(f.axis->quick_stop().is_ok());
  ASSERT_TRUE(f.axis->fault_reset().is_ok());
  ASSERT_TRUE(f.axis->write_position(0.1).is_ok());
  ASSERT_TRUE(f.axis->write_position(0.2).is_ok());  // replaces 0.1: only the newest is sent
  f.bus->hold(false);
  ASSERT_TRUE(f.bus->wait_for_position(0.2));
  std::vector<std::string> calls = f.bus->calls();
  std::vector<std::string> after;
  bool started = false;
  for (const auto& c : calls) {
    if (c == "mode pp") started = true;
    if (started) after.push_back(c);
  }
  ASSERT_EQ(after.size(), 4u);
  EXPECT_EQ(after[0], "mode pp");
  EXPECT_EQ(after[1], "quick_stop");
  EXPECT_EQ(after[2], "fault_reset");
  EXPECT_EQ(after[3], "write " + std::to_string(0.2));
}

TEST(AsyncAxis, BusErrorsComeBackOnTheNextCall) {
  Fixture f;
  f.axis->configure();
  f.axis->activate();
  f.bus->fail_writes(true);
  ASSERT_TRUE(f.axis->write_position(0.3).is_ok());  // queued: the bus has not answered yet
  CycleResult next;
  for (int i = 0; i < 1000; ++i) {
    next = f.axis->write_position(0.3);
    if (!next.is_ok()) break;
    std::this_thread::sleep_for(2ms);
  }
  ASSERT_FALSE(next.is_ok());
  EXPECT_NE(next.error.find("exception 4"), std::string::npos) << next.error;
  f.bus->fail_reads(true);
  CycleResult r;
  AxisState s;
  for (int i = 0; i < 1000; ++i) {
    r = f.axis->read(&s);
    if (!r.is_ok()) break;
    std::this_thread::sleep_for(2ms);
  }
  ASSERT_FALSE(r.is_ok());
  EXPECT_NE(r.error.find("no reply"), std::string::npos);
}

TEST(AsyncAxis, ARefusedSetPointIsRetriedUntilTheBusTakesIt) {
  Fixture f;
  f.axis->configure();
  f.axis->activate();
  f.bus->fail_writes(true);
  ASSERT_TRUE(f.axis->write_position(0.4).is_ok());  // one-shot: never sent again by the caller
  auto writes_of = [&](const std::string& what) {
    int n = 0;
    for (const auto& c : f.bus->calls()) n += c == what ? 1 : 0;
    return n;
  };
  const std::string write_04 = "write " + std::to_string(0.4);
  for (int i = 0; i < 1000 && writes_of(write_04) < 3; ++i) std::this_thread::sleep_for(2ms);
  EXPECT_GE(writes_of(write_04), 3) << "the refused set-point was not tried again";
  f.bus->fail_writes(false);
  EXPECT_TRUE(f.bus->wait_for_position(0.4)) << "the set-point was lost after the bus recovered";
  // A newer set-point replaces a refused one: the old one is not written after it.
  f.bus->fail_writes(true);
  f.axis->write_position(-0.2);  // may return the earlier refusal: the call still queues -0.2
  for (int i = 0; i < 1000 && writes_of("write " + std::to_string(-0.2)) < 2; ++i) {
    std::this_thread::sleep_for(2ms);
  }
  f.axis->write_position(0.1);  // may report the refused -0.2: the call still queues 0.1
  f.bus->fail_writes(false);
  EXPECT_TRUE(f.bus->wait_for_position(0.1));
  std::this_thread::sleep_for(20ms);  // a few worker periods
  const auto calls = f.bus->calls();
  ASSERT_FALSE(calls.empty());
  std::string last_write;
  for (const auto& c : calls) {
    if (c.rfind("write ", 0) == 0) last_write = c;
  }
  EXPECT_EQ(last_write, "write " + std::to_string(0.1));
  // A command cancels the retry: after a quick stop the refused set-point is not written.
  f.bus->fail_writes(true);
  f.axis->write_position(0.6);
  for (int i = 0; i < 1000 && writes_of("write " + std::to_string(0.6)) < 1; ++i) {
    std::this_thread::sleep_for(2ms);
  }
  f.axis->quick_stop();
  f.bus->fail_writes(false);
  std::this_thread::sleep_for(50ms);
  const auto after = f.bus->calls();
  const auto stop = std::find(after.begin(), after.end(), "quick_stop");
  ASSERT_NE(stop, after.end());
  EXPECT_EQ(std::count(stop, after.end(), "write " + std::to_string(0.6)), 0)
      << "the refused set-point was written after the quick stop";
}

// Enabling again after a quick stop and a fault reset (the daemon's drive recovery): the commands
// still queued behind a slow bus reply reach the drive before it is enabled, and the worker runs
// on.
TEST(AsyncAxis, ActivateAgainRunsTheQueuedCommandsFirstAndRestartsTheWorker) {
  Fixture f;
  f.axis->configure();
  f.axis->activate();
  ASSERT_TRUE(f.bus->wait_for_reads(2));
  f.bus->hold(true);
  for (int i = 0; i < 500 && !f.bus->waiting_in_bus(); ++i) std::this_thread::sleep_for(1ms);
  ASSERT_TRUE(f.bus->waiting_in_bus()) << "the worker is in a bus call";
  ASSERT_TRUE(f.axis->quick_stop().is_ok());
  ASSERT_TRUE(f.axis->fault_reset().is_ok());
  std::thread enable([&] { f.axis->activate(); });
  std::this_thread::sleep_for(20ms);
  f.bus->hold(false);
  enable.join();
  const std::vector<std::string> calls = f.bus->calls();
  const std::vector<std::string> expected = {"configure", "activate", "quick_stop", "fault_reset",
                                             "activate"};
  EXPECT_EQ(calls, expected);
  const int reads_before = [&] {
    AxisState s;
    (void)f.axis->read(&s);
    return static_cast<int>(s.measured_at_ns);
  }();
  ASSERT_TRUE(f.bus->wait_for_reads(reads_before + 3)) << "the worker runs again";
  ASSERT_TRUE(f.axis->write_position(0.25).is_ok());
  EXPECT_TRUE(f.bus->wait_for_position(0.25));
}

// A drive that stopped answering and came back (the daemon sets it up again and enables it):
// the set-points it refused while it was gone are not reported by the first call after enabling.
TEST(AsyncAxis, ActivateAgainForgetsTheBusErrorsOfTheRunBefore) {
  Fixture f;
  f.axis->configure();
  f.axis->activate();
  f.bus->fail_writes(true);
  ASSERT_TRUE(f.axis->write_position(0.3).is_ok());
  const auto refused = [&] {
    for (const auto& c : f.bus->calls()) {
      if (c == "write " + std::to_string(0.3)) return true;
    }
    return false;
  };
  for (int i = 0; i < 1000 && !refused(); ++i) std::this_thread::sleep_for(2ms);
  ASSERT_TRUE(refused()) << "the worker never tried the set-point";
  std::this_thread::sleep_for(20ms);  // the refusal is now the deferred error of this run
  f.bus->fail_writes(false);
  f.axis->activate();
  const CycleResult mode = f.axis->set_mode(AxisMode::kCyclicSynchronousPosition);
  EXPECT_TRUE(mode.is_ok()) << mode.error;
  ASSERT_TRUE(f.axis->write_position(0.2).is_ok());
  EXPECT_TRUE(f.bus->wait_for_position(0.2));
}

// Configuring again an axis its driver gave up (the daemon's recovery of a lost drive): the worker
// stops first, so nothing else talks to the drive while it is set up, and activate() restarts it.
TEST(AsyncAxis, ConfigureAgainStopsTheWorkerUntilActivate) {
  Fixture f;
  f.axis->configure();
  f.axis->activate();
  ASSERT_TRUE(f.bus->wait_for_reads(3));
  f.axis->configure();
  const int reads_after = f.bus->reads();
  const auto calls = f.bus->calls();
  EXPECT_EQ(std::count(calls.begin(), calls.end(), "configure"), 2);
  std::this_thread::sleep_for(30ms);  // six worker periods
  EXPECT_EQ(f.bus->reads(), reads_after) << "the worker still reads while the drive is set up";
  EXPECT_FALSE(f.axis->write_position(0.1).is_ok()) << "a set-point before activate()";
  f.axis->activate();
  ASSERT_TRUE(f.bus->wait_for_reads(reads_after + 3)) << "the worker runs again";
  ASSERT_TRUE(f.axis->write_position(0.1).is_ok());
  EXPECT_TRUE(f.bus->wait_for_position(0.1));
}

TEST(AsyncAxis, DeactivateStopsTheWorkerThenDisablesTheDrive) {
  Fixture f;
  f.axis->configure();
  f.axis->activate();
  ASSERT_TRUE(f.bus->wait_for_reads(3)) << "the worker reads at its rate without set-points";
  f.axis->deactivate();
  const std::vector<std::string> calls = f.bus->calls();
  ASSERT_FALSE(calls.empty());
  EXPECT_EQ(calls.back(), "deactivate");
  EXPECT_FALSE(f.axis->write_position(0.1).is_ok());
}

}  // namespace
}  // namespace ptz::drivers
