// CanopenAxis against the simulated CiA 402 drive over the UDP frame transport on loopback
// (hub on an ephemeral port, so these tests run in parallel).
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>
#include <numbers>
#include <thread>

#include "drivers/canopen/canopen_axis.hpp"
#include "drivers/canopen/udp_transport.hpp"
#include "sim/canopen/cia402_slave.hpp"

namespace ptz::drivers::canopen {
namespace {

constexpr std::uint8_t kNode = 5;

sim::canopen::Cia402SlaveOptions slave_options() {
  sim::canopen::Cia402SlaveOptions o;
  o.node_id = kNode;
  o.dynamics.max_velocity_rad_s = 1.5;
  o.dynamics.max_acceleration_rad_s2 = 8.0;
  o.dynamics.quick_stop_deceleration_rad_s2 = 16.0;
  o.dynamics.encoder_bits = 20;
  o.dynamics.initial_position_rad = 0.25;  // the encoder reads 0 here until homed
  o.home_switch_rad = 0.0;
  return o;
}

CanopenAxisOptions axis_options() {
  CanopenAxisOptions o;
  o.name = "pan";
  o.node_id = kNode;
  o.encoder_bits = 20;
  o.limits.min_rad = -2.0;
  o.limits.max_rad = 2.0;
  o.limits.max_velocity_rad_s = 1.0;
  o.limits.max_acceleration_rad_s2 = 4.0;
  o.homing_speed_rad_s = 0.5;
  return o;
}

struct Rig {
  explicit Rig(sim::canopen::Cia402SlaveOptions so = slave_options(),
               CanopenAxisOptions ao = axis_options()) {
    UdpTransportOptions t;
    t.hub_port = hub.port();
    host = std::make_unique<sim::canopen::SlaveHost>(
        std::make_unique<UdpCanTransport>(t), std::vector<sim::canopen::Cia402SlaveOptions>{so});
    CanopenBusOptions bo;
    bo.sync_hz = 100.0;
    bus = std::make_unique<CanopenBus>(std::make_unique<UdpCanTransport>(t), bo);
    axis = std::make_unique<CanopenAxis>(*bus, ao);
  }
  UdpCanHub hub{0};
  std::unique_ptr<sim::canopen::SlaveHost> host;
  std::unique_ptr<CanopenBus> bus;
  std::unique_ptr<CanopenAxis> axis;

  AxisState state() {
    AxisState s;
    axis->read(&s);
    return s;
  }
  bool wait(const std::function<bool()>& done, double seconds = 5.0) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    while (!done()) {
      if (std::chrono::steady_clock::now() > end) return false;
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    return true;
  }
  bool settle_at(double rad) {
    return wait([&] {
      const auto s = state();
      return std::abs(s.position_rad - rad) < 2e-4 && std::abs(s.velocity_rad_s) < 1e-3;
    });
  }
  // What a failed wait leaves to read: the drive as the axis and the simulated drive see it,
  // and how close the master's heartbeat came to the drive's 50 ms deadline.
  std::string describe() {
    const auto s = state();
    const auto [lost, last_emcy] = host->with_slave(0, [](sim::canopen::Cia402Slave& d) {
      return std::make_pair(d.events().heartbeat_lost_at.has_value(), d.events().last_emcy);
    });
    char text[256];
    std::snprintf(text, sizeof text,
                  "position %.6f rad, velocity %.6f rad/s, drive %s, error 0x%04X%s%s; the drive "
                  "lost the master heartbeat: %s, last EMCY 0x%04X; longest heartbeat gap %.1f ms",
                  s.position_rad, s.velocity_rad_s, to_string(s.drive_state),
                  static_cast<unsigned>(s.error_code), s.error_text.empty() ? "" : " ",
                  s.error_text.c_str(), lost ? "yes" : "no", static_cast<unsigned>(last_emcy),
                  1e-6 * static_cast<double>(bus->counters().heartbeat_gap_max_ns.load()));
    return text;
  }
  double slave_true_position() {
    return host->with_slave(0, [](sim::canopen::Cia402Slave& s) { return s.dynamics().true_position_rad(); });
  }
};

TEST(CanopenAxisItest, BootHomeSlewTrackPark) {
  Rig rig;
  rig.axis->configure();
  EXPECT_EQ(rig.axis->drive_nmt_state(), NmtState::kOperational);
  EXPECT_EQ(rig.axis->device_name(), "ptztrack-sim CiA 402 servo");  // segmented upload
  // Boot wrote the limits and the master heartbeat consumer into the drive.
  EXPECT_EQ(static_cast<std::int32_t>(sdo_value(rig.axis->sdo_upload(od::kSoftwareLimitMax).data)),
            rig.axis->to_counts(2.0));
  EXPECT_EQ(sdo_value(rig.axis->sdo_upload({od::kConsumerHeartbeat, 1}).data), (0x7Fu << 16) | 50u);
  rig.axis->activate();
  EXPECT_EQ(rig.state().drive_state, DriveState::kEnabled);

  // Home: method 19 drives to the switch (true 0) and sets the encoder there.
  ASSERT_TRUE(rig.axis->home().is_ok());
  EXPECT_EQ(rig.state().drive_state, DriveState::kHoming);
  ASSERT_TRUE(rig.wait([&] { return rig.axis->homed(); }, 10.0)) << rig.describe();
  EXPECT_NEAR(rig.slave_true_position(), 0.0, 1e-4);
  EXPECT_NEAR(rig.state().position_rad, 0.0, 1e-4);

  // Slew (profile position).
  ASSERT_TRUE(rig.axis->set_mode(AxisMode::kProfilePosition).is_ok());
  ASSERT_TRUE(rig.axis->write_position(1.0).is_ok());
  ASSERT_TRUE(rig.settle_at(1.0)) << rig.describe();
  EXPECT_NEAR(rig.slave_true_position(), 1.0, 1e-4);
  EXPECT_EQ(rig.axis->write_position(2.5).status, CycleStatus::kError);  // soft limit

  // Track a 0.5 Hz sinusoid in CSP at the 100 Hz SYNC for 3 s.
  ASSERT_TRUE(rig.axis->set_mode(AxisMode::kCyclicSynchronousPosition).is_ok());
  const double amplitude = 0.2;
  const TimeNs t0 = rig.axis->setpoint_time_ns();
  const auto reference = [&](TimeNs t) {
    return 1.0 + amplitude * std::sin(std::numbers::pi * static_cast<double>(t - t0) * 1e-9);
  };
  std::uint64_t seen = rig.axis->samples();
  double sum_sq = 0.0;
  int n = 0;
  const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(3);
  while (std::chrono::steady_clock::now() < end) {
    if (rig.axis->samples() == seen) {
      std::this_thread::sleep_for(std::chrono::microseconds(300));
      continue;
    }
    seen = rig.axis->samples();
    AxisState s;
    ASSERT_TRUE(rig.axis->read(&s).is_ok());
    if (s.measured_at_ns > t0 + 200'000'000) {
      const double e = s.position_rad - reference(s.measured_at_ns);
      sum_sq += e * e;
      ++n;
    }
    const TimeNs when = rig.axis->setpoint_time_ns();
    ASSERT_TRUE(rig.axis->write_position(reference(std::max(when, t0))).is_ok());
  }
  ASSERT_GT(n, 100);
  EXPECT_LT(std::sqrt(sum_sq / n), 0.005);

  // Park.
  ASSERT_TRUE(rig.axis->set_mode(AxisMode::kProfilePosition).is_ok());
  ASSERT_TRUE(rig.axis->write_position(0.0).is_ok());
  ASSERT_TRUE(rig.settle_at(0.0)) << rig.describe();
  rig.axis->deactivate();
  EXPECT_EQ(rig.state().drive_state, DriveState::kDisabled);
  EXPECT_EQ(rig.bus->counters().sdo_failures.load(), 0u);
}

TEST(CanopenAxisItest, HeartbeatLossQuickStopsTheDriveAndIsReported) {
  Rig rig;
  rig.axis->configure();
  rig.axis->activate();
  ASSERT_TRUE(rig.axis->write_position(-1.8).is_ok());  // a long slew at 1 rad/s
  ASSERT_TRUE(rig.wait([&] { return std::abs(rig.state().velocity_rad_s) > 0.9; }));
  rig.bus->set_heartbeat_enabled(false);  // the daemon "hangs": no master heartbeat
  const auto silent_from = std::chrono::steady_clock::now();
  ASSERT_TRUE(rig.wait([&] { return rig.state().drive_state == DriveState::kFault; }));
  AxisState s;
  const CycleResult r = rig.axis->read(&s);
  EXPECT_EQ(r.status, CycleStatus::kError);
  EXPECT_EQ(s.error_code, emcy::kHeartbeat);
  EXPECT_NE(s.error_text.find("heartbeat"), std::string::npos) << s.error_text;
  EXPECT_NE(r.error.find("0x8130"), std::string::npos) << r.error;
  EXPECT_TRUE(s.communication_fault) << "the daemon may clear a missed heartbeat itself";
  // The drive stopped on its own, short of the target.
  const auto events = rig.host->with_slave(0, [](sim::canopen::Cia402Slave& sl) { return sl.events(); });
  ASSERT_TRUE(events.heartbeat_lost_at.has_value());
  ASSERT_TRUE(rig.wait([&] {
    return rig.host->with_slave(0, [](sim::canopen::Cia402Slave& sl) {
      return sl.events().stopped_at.has_value();
    });
  }));
  EXPECT_GT(rig.state().position_rad, -1.7);
  // Recovery: heartbeat back, fault reset, enable.
  rig.bus->set_heartbeat_enabled(true);
  const auto silence = std::chrono::steady_clock::now() - silent_from;
  // The longest gap between heartbeats sent: at least a period (10 ms), and not the silence asked
  // for above (it measures the sending thread's own lateness).
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  const std::int64_t gap_ns = rig.bus->counters().heartbeat_gap_max_ns.load();
  EXPECT_GE(gap_ns, 9'000'000);
  EXPECT_LT(gap_ns, std::chrono::duration_cast<std::chrono::nanoseconds>(silence).count());
  ASSERT_TRUE(rig.axis->fault_reset().is_ok());
  ASSERT_TRUE(rig.wait([&] { return rig.state().drive_state == DriveState::kDisabled; }));
  rig.axis->activate();
  EXPECT_EQ(rig.state().drive_state, DriveState::kEnabled);
}

TEST(CanopenAxisItest, EmcyIsDecodedAndFaultResetRecovers) {
  Rig rig;
  rig.axis->configure();
  rig.axis->activate();
  rig.host->inject_fault(0, emcy::kOverCurrent);
  ASSERT_TRUE(rig.wait([&] { return rig.state().drive_state == DriveState::kFault; }));
  AxisState s;
  const CycleResult r = rig.axis->read(&s);
  EXPECT_EQ(r.status, CycleStatus::kError);
  EXPECT_EQ(s.error_code, 0x2310u);
  EXPECT_EQ(s.error_text, "continuous over-current");
  EXPECT_FALSE(s.communication_fault) << "the operator's to clear";
  EXPECT_GE(rig.axis->emergencies(), 1u);
  ASSERT_TRUE(rig.axis->fault_reset().is_ok());
  ASSERT_TRUE(rig.wait([&] { return rig.state().drive_state == DriveState::kDisabled; }));
  rig.axis->activate();
  s = rig.state();
  EXPECT_EQ(s.drive_state, DriveState::kEnabled);
  EXPECT_EQ(s.error_code, 0u);  // EMCY 0x0000 (error reset) received
  ASSERT_TRUE(rig.axis->write_position(0.3).is_ok());
  EXPECT_TRUE(rig.settle_at(0.3)) << rig.describe();

  // Reset and enable at once, the moment the fault shows (the daemon's recovery): activate()
  // returns only once the drive is enabled, though the controller saw it enabled a SYNC ago.
  for (int i = 0; i < 5; ++i) {
    rig.host->inject_fault(0, emcy::kOverCurrent);
    ASSERT_TRUE(rig.wait([&] { return rig.state().drive_state == DriveState::kFault; }));
    ASSERT_TRUE(rig.axis->fault_reset().is_ok());
    rig.axis->activate();
    EXPECT_EQ(rig.state().drive_state, DriveState::kEnabled) << "round " << i;
  }
}

TEST(CanopenAxisItest, SdoAbortIsSurfacedWithItsCode) {
  Rig rig;
  rig.axis->configure();
  const SdoResult missing = rig.axis->sdo_upload({0x5555, 0});
  EXPECT_EQ(missing.status, SdoStatus::kAborted);
  EXPECT_EQ(missing.abort_code, 0x06020000u);
  const SdoResult read_only = rig.axis->sdo_download(od::kStatusword, 0, 2);
  EXPECT_EQ(read_only.abort_code, 0x06010002u);
  const std::string text = read_only.describe("download", od::kStatusword, kNode);
  EXPECT_NE(text.find("attempt to write a read only object"), std::string::npos) << text;
  // A configuration the drive refuses fails configure() with the code and the object.
  auto so = slave_options();
  so.node_id = kNode;
  Rig strict(so);
  strict.host->with_slave(0, [](sim::canopen::Cia402Slave& sl) {
    sl.object_dictionary().find(od::kFollowingErrorWindow)->max = 10;  // a drive with a tight range
    return 0;
  });
  try {
    strict.axis->configure();
    FAIL() << "configure() should have thrown";
  } catch (const std::runtime_error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("0x6065:00"), std::string::npos) << what;
    EXPECT_NE(what.find("0x06090031"), std::string::npos) << what;
  }
}

TEST(CanopenAxisItest, SilentDriveIsLostAndSdoTimesOut) {
  Rig rig;
  rig.axis->configure();
  rig.host->with_slave(0, [](sim::canopen::Cia402Slave& sl) {
    sl.set_silent(true);
    return 0;
  });
  ASSERT_TRUE(rig.wait([&] {
    AxisState s;
    return rig.axis->read(&s).status == CycleStatus::kDeactivate;
  }));
  AxisState s;
  EXPECT_NE(rig.axis->read(&s).error.find("drive lost"), std::string::npos);
  const SdoResult r = rig.axis->sdo_upload(od::kStatusword);
  EXPECT_EQ(r.status, SdoStatus::kTimeout);
  EXPECT_EQ(r.abort_code, 0x05040000u);
}

}  // namespace
}  // namespace ptz::drivers::canopen
