// Integration: every scenario fault kind is simulated by the real-time ptztrack-sim through the
// device's own protocol, as the daemon's drivers see it. tests/sim/fault_scenario.toml applies, 4 s
// in and for 2 s where they last: drive_fault on master_tilt (CANopen EMCY 0x7500 -> Fault),
// emergency on slave_tilt (Modbus alarm 3 -> fault bit), heartbeat_loss on master_pan (the slave
// goes silent: the axis reports the drive lost), modbus_timeout on slave_pan (reads time out, then
// recover), packet_drop on the master camera (frames arrive with missing packets) and camera_lost
// on the slave camera (it leaves the network and comes back); then, at 8 s, drive_reboot on
// master_pan (a power cycle: the axis configures it again).
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <memory>
#include <string>
#include <thread>

#include "drivers/aravis/aravis_camera.hpp"
#include "drivers/canopen/canopen_axis.hpp"
#include "drivers/canopen/canopen_bus.hpp"
#include "drivers/canopen/udp_transport.hpp"
#include "drivers/modbus/modbus_axis.hpp"
#include "drivers/modbus/modbus_link.hpp"
#include "drivers/modbus/register_map.hpp"
#include "sim/gv_client.hpp"
#include "tests/sim/sim_process.hpp"

namespace ptz::sim {
namespace {

using namespace ptz::sim::testing;
namespace dc = drivers::canopen;
namespace dm = drivers::modbus;
using drivers::AxisState;
using drivers::CycleStatus;
using drivers::DriveState;

bool listed(const std::string& serial) {
  const auto ids = list_devices();
  return std::any_of(ids.begin(), ids.end(),
                     [&](const std::string& id) { return id.find(serial) != std::string::npos; });
}

TEST(SimRigFaults, EveryFaultKindIsSimulatedThroughItsProtocol) {
  PTZ_RUN_IN_NETNS("SimRigFaults.EveryFaultKindIsSimulatedThroughItsProtocol");
  SimProcess sim({"--scenario", kSource + "/tests/sim/fault_scenario.toml", "--duration", "30"},
                 "faults");
  ASSERT_TRUE(sim.wait_stderr("drive slave_tilt:", 60.0)) << sim.err();

  dc::CanopenBus bus(std::make_unique<dc::UdpCanTransport>(dc::UdpTransportOptions{}),
                     dc::CanopenBusOptions{});
  auto canopen_axis = [&](const char* name, std::uint8_t node) {
    dc::CanopenAxisOptions o;
    o.name = name;
    o.node_id = node;
    o.limits = {-1.0, 1.0, 0.5, 1.0};
    return std::make_unique<dc::CanopenAxis>(bus, o);
  };
  auto master_pan = canopen_axis("master_pan", 1);
  auto master_tilt = canopen_axis("master_tilt", 2);
  dm::LinkOptions lo;
  lo.port = 1502;
  lo.response_timeout_s = 0.05;
  lo.reconnect_max_s = 0.2;
  auto link = std::make_shared<dm::ModbusLink>(lo);
  const auto map = dm::load_register_map(kSource + "/drivers/modbus/profiles/plain_position.regmap");
  auto modbus_axis = [&](const char* name, int unit) {
    dm::ModbusAxisOptions o;
    o.name = name;
    o.unit_id = unit;
    o.limits = {-1.0, 1.0, 0.5, 1.0};
    o.call_timeout_s = 0.1;
    o.failures_to_deactivate = 1000;
    return std::make_unique<dm::ModbusAxis>(o, map, link);
  };
  auto slave_pan = modbus_axis("slave_pan", 1);
  auto slave_tilt = modbus_axis("slave_tilt", 2);
  for (drivers::Axis* a : std::initializer_list<drivers::Axis*>{master_pan.get(), master_tilt.get(),
                                                               slave_pan.get(), slave_tilt.get()}) {
    ASSERT_NO_THROW(a->configure()) << a->name();
    ASSERT_NO_THROW(a->activate()) << a->name();
  }
  drivers::aravis::AravisCameraOptions co;
  co.name = "master";
  co.serial = "ITEST-M";
  co.packet_size_bytes = 1400;  // many packets per frame: a 5 % loss hits nearly every frame
  co.packet_resend = false;
  drivers::aravis::AravisCamera cam(co);
  ASSERT_NO_THROW(cam.configure());
  cam.activate();
  ASSERT_TRUE(listed("ITEST-S"));

  ASSERT_TRUE(sim.wait_stderr("fault camera_lost on slave", 15.0)) << sim.err();
  // Within the 2 s of the lasting faults:
  AxisState s;
  ASSERT_TRUE(wait_for([&] { master_tilt->read(&s); return s.drive_state == DriveState::kFault; }, 1.0));
  EXPECT_EQ(s.error_code, 0x7500u) << s.error_text;
  ASSERT_TRUE(wait_for([&] { slave_tilt->read(&s); return s.drive_state == DriveState::kFault; }, 1.0));
  EXPECT_EQ(s.error_code, 3u) << s.error_text;
  drivers::CycleResult r;
  ASSERT_TRUE(wait_for([&] { r = master_pan->read(&s); return !r.is_ok(); }, 1.0))
      << "heartbeat_loss: the CANopen axis still sees its drive";
  EXPECT_NE(r.error.find("drive lost"), std::string::npos) << r.error;
  ASSERT_TRUE(wait_for([&] { return !slave_pan->read(&s).is_ok(); }, 1.0))
      << "modbus_timeout: the Modbus drive still answers";
  EXPECT_FALSE(listed("ITEST-S")) << "camera_lost: the slave camera is still on the network";
  const auto before = cam.counters();
  drivers::Frame f;
  for (int i = 0; i < 15; ++i) cam.take_latest(&f, 500'000'000);
  const auto during = cam.counters();
  EXPECT_GT(during.missing_packets + during.incomplete + during.failed,
            before.missing_packets + before.incomplete + before.failed)
      << "packet_drop: no packet went missing";

  // After the lasting faults end (6 s): Modbus answers again, the slave camera is back.
  EXPECT_TRUE(wait_for([&] { return slave_pan->read(&s).is_ok(); }, 5.0)) << "modbus still silent";
  EXPECT_TRUE(wait_for([&] { return listed("ITEST-S"); }, 5.0)) << "slave camera did not return";
  // drive_reboot on master_pan (8 s, off for 0.5 s): the axis loses the drive, and once it has
  // booted (pre-operational, dictionary at defaults) a second configure() sets it up again.
  ASSERT_TRUE(sim.wait_stderr("fault drive_reboot on master_pan", 10.0)) << sim.err();
  EXPECT_TRUE(wait_for(
      [&] { return master_pan->read(&s).status == drivers::CycleStatus::kDeactivate; }, 1.0))
      << "drive_reboot: the CANopen axis still sees its drive";
  std::this_thread::sleep_for(std::chrono::milliseconds(600));  // off 0.5 s, then it boots
  ASSERT_NO_THROW(master_pan->configure());
  ASSERT_NO_THROW(master_pan->activate());
  EXPECT_TRUE(wait_for(
      [&] {
        r = master_pan->read(&s);
        return r.is_ok() && s.drive_state == DriveState::kEnabled;
      },
      2.0))
      << r.error;
  cam.deactivate();
  EXPECT_EQ(sim.stop(), 0) << sim.err();
}

}  // namespace
}  // namespace ptz::sim
