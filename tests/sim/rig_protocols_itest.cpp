// Integration: the real ptztrack-sim binary serves its drives over the real protocols, and the
// motion they command is the motion its cameras render and its truth file records. Inside a private
// network namespace the test enables master_pan (CANopen CiA 402 over the UDP CAN hub
// 127.0.0.1:11898) with drivers::canopen::CanopenAxis and slave_pan (Modbus TCP unit 1 on
// 127.0.0.1:1502) with drivers::modbus::ModbusAxis, commands profile moves, and checks the encoder
// read back, the truth file's drive and frame records, and that the master camera's image (pulled
// with drivers::aravis::AravisCamera) shifted by the pan.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <string>

#include "drivers/aravis/aravis_camera.hpp"
#include "drivers/canopen/canopen_axis.hpp"
#include "drivers/canopen/canopen_bus.hpp"
#include "drivers/canopen/udp_transport.hpp"
#include "drivers/modbus/modbus_axis.hpp"
#include "drivers/modbus/modbus_link.hpp"
#include "drivers/modbus/register_map.hpp"
#include "sim/truth.hpp"
#include "tests/sim/sim_process.hpp"

namespace ptz::sim {
namespace {

using namespace ptz::sim::testing;
namespace dc = drivers::canopen;
namespace dm = drivers::modbus;
using drivers::AxisState;
using drivers::Frame;

constexpr double kMasterPanTarget = 0.1;   // rad
constexpr double kSlavePanTarget = 0.05;   // rad
constexpr double kMasterFocalPx = 554.0;   // tests/sim/itest_scenario.toml
constexpr double kSettledRad = 1e-3;
constexpr drivers::TimeNs kTakeTimeoutNs = 2'000'000'000;

AxisState read(drivers::Axis& axis) {
  AxisState s;
  axis.read(&s);
  return s;
}

bool settle(drivers::Axis& a, double target, double seconds) {
  return wait_for([&] {
    const AxisState s = read(a);
    return std::abs(s.position_rad - target) < kSettledRad && std::abs(s.velocity_rad_s) < 1e-3;
  }, seconds);
}

// A frame exposed after `after_ns` (steady clock).
Frame fresh_frame(drivers::aravis::AravisCamera& cam, drivers::TimeNs after_ns) {
  Frame f;
  for (int i = 0; i < 30; ++i) {
    if (!cam.take_latest(&f, kTakeTimeoutNs).is_ok()) continue;
    if (f.status == drivers::FrameStatus::kComplete && f.exposure_mid_ns > after_ns) return f;
  }
  ADD_FAILURE() << "no fresh complete frame from " << cam.name();
  return f;
}

drivers::TimeNs now_ns() { return dc::steady_now_ns(); }

// Horizontal image shift s (px) that best maps `before` onto `after` (after[x + s] ~ before[x]),
// over the middle rows; and the mean absolute difference at that shift and at 0.
struct Shift {
  int px = 0;
  double residual = 0.0, unshifted = 0.0;
};
Shift horizontal_shift(const Frame& before, const Frame& after, int max_shift) {
  const int w = before.width, h = before.height;
  auto mad = [&](int s) {
    double sum = 0.0;
    long n = 0;
    for (int y = h / 4; y < 3 * h / 4; y += 2) {
      for (int x = max_shift; x < w - max_shift; ++x) {
        sum += std::abs(int(before.data[size_t(y) * w + x]) - int(after.data[size_t(y) * w + x + s]));
        ++n;
      }
    }
    return sum / double(n);
  };
  Shift best;
  best.residual = 1e9;
  for (int s = -max_shift; s <= max_shift; ++s) {
    const double m = mad(s);
    if (m < best.residual) best = {s, m, 0.0};
  }
  best.unshifted = mad(0);
  return best;
}

TEST(SimRigProtocols, CommandedMotionIsEncoderTruthAndImage) {
  PTZ_RUN_IN_NETNS("SimRigProtocols.CommandedMotionIsEncoderTruthAndImage");
  const std::string truth = "/tmp/ptz_rig_protocols_truth_" + std::to_string(getpid()) + ".jsonl";
  SimProcess sim({"--scenario", kSource + "/tests/sim/itest_scenario.toml", "--duration", "90",
                  "--truth", truth},
                 "protocols");
  ASSERT_TRUE(sim.started());
  // The last drive line is printed once every server is up (after the panorama is rendered).
  ASSERT_TRUE(sim.wait_stderr("drive slave_tilt:", 60.0)) << sim.err();
  const std::string banner = sim.err();
  EXPECT_NE(banner.find("master_pan: canopen node 1 on udp hub 127.0.0.1:11898"), std::string::npos)
      << banner;
  EXPECT_NE(banner.find("slave_pan: modbus unit 1 on tcp 127.0.0.1:1502"), std::string::npos)
      << banner;

  // CANopen: the daemon's driver over the UDP frame transport to the simulator's hub.
  dc::UdpTransportOptions t;  // defaults: 127.0.0.1:11898
  dc::CanopenBusOptions bo;
  bo.sync_hz = 100.0;
  dc::CanopenBus bus(std::make_unique<dc::UdpCanTransport>(t), bo);
  dc::CanopenAxisOptions co;
  co.name = "master_pan";
  co.node_id = 1;
  co.encoder_bits = 20;
  co.limits = {-3.0, 3.0, 1.0, 2.0};
  dc::CanopenAxis master_pan(bus, co);
  ASSERT_NO_THROW(master_pan.configure());
  ASSERT_NO_THROW(master_pan.activate());
  ASSERT_TRUE(master_pan.set_mode(drivers::AxisMode::kProfilePosition).is_ok());

  // Modbus TCP: the daemon's driver with the generic (plain_position) profile.
  dm::LinkOptions lo;
  lo.host = "127.0.0.1";
  lo.port = 1502;
  lo.response_timeout_s = 0.1;
  auto link = std::make_shared<dm::ModbusLink>(lo);
  dm::ModbusAxisOptions mo;
  mo.name = "slave_pan";
  mo.unit_id = 1;
  mo.limits = {-3.0, 3.0, 1.5, 3.0};
  mo.call_timeout_s = 0.2;
  dm::ModbusAxis slave_pan(
      mo, dm::load_register_map(kSource + "/drivers/modbus/profiles/plain_position.regmap"), link);
  ASSERT_NO_THROW(slave_pan.configure());
  ASSERT_NO_THROW(slave_pan.activate());
  ASSERT_TRUE(slave_pan.set_mode(drivers::AxisMode::kProfilePosition).is_ok());

  // Both start at the scenario's initial pan (0).
  EXPECT_NEAR(read(master_pan).position_rad, 0.0, kSettledRad);
  EXPECT_NEAR(read(slave_pan).position_rad, 0.0, kSettledRad);

  drivers::aravis::AravisCameraOptions ao;
  ao.name = "master";
  ao.serial = "ITEST-M";
  ao.frame_rate_hz = 30.0;
  ao.exposure_s = 0.004;
  ao.packet_size_bytes = 8000;
  drivers::aravis::AravisCamera cam(ao);
  ASSERT_NO_THROW(cam.configure());
  cam.activate();
  const Frame before = fresh_frame(cam, now_ns());

  const drivers::TimeNs command_ns = now_ns();
  ASSERT_TRUE(master_pan.write_position(kMasterPanTarget).is_ok());
  ASSERT_TRUE(slave_pan.write_position(kSlavePanTarget).is_ok());
  // (a) the encoders follow the command through the protocols.
  EXPECT_TRUE(wait_for([&] { return std::abs(read(master_pan).position_rad) > 0.01; }, 2.0))
      << "master_pan did not start moving";
  ASSERT_TRUE(settle(master_pan, kMasterPanTarget, 10.0)) << read(master_pan).position_rad;
  ASSERT_TRUE(settle(slave_pan, kSlavePanTarget, 10.0)) << read(slave_pan).position_rad;
  const double master_enc = read(master_pan).position_rad;
  const double slave_enc = read(slave_pan).position_rad;
  const drivers::TimeNs settled_ns = now_ns();
  const Frame after = fresh_frame(cam, settled_ns + 50'000'000);
  cam.deactivate();

  // (c) the master image moved by the pan: a clockwise pan moves the scene left by ~f tan(dpan).
  ASSERT_EQ(before.data.size(), after.data.size());
  auto mean = [](const Frame& f) {
    double m = 0.0;
    for (auto v : f.data) m += v;
    return f.data.empty() ? 0.0 : m / double(f.data.size());
  };
  ASSERT_GT(mean(before), 20.0) << before.width << "x" << before.height << " id " << before.frame_id;
  ASSERT_GT(mean(after), 20.0) << after.width << "x" << after.height << " id " << after.frame_id;
  const Shift shift = horizontal_shift(before, after, 100);
  const double expected = -kMasterFocalPx * std::tan(kMasterPanTarget);
  EXPECT_NEAR(shift.px, expected, 6.0) << "residual " << shift.residual;
  EXPECT_GT(shift.unshifted, 2.0 * shift.residual) << "the image did not change with the pan";

  master_pan.deactivate();
  slave_pan.deactivate();
  EXPECT_EQ(sim.stop(), 0) << sim.err();

  // (b) the truth file records the same motion: drive samples and the rendered frames' poses.
  std::ifstream in(truth);
  ASSERT_TRUE(in.good()) << truth;
  std::string line;
  double last_true_m = NAN, last_enc_m = NAN, last_true_s = NAN, max_m = -1e9;
  bool after_frame_found = false;
  const std::uint64_t after_hash = frame_hash(after.data.data(), after.data.size());
  const std::uint64_t before_hash = frame_hash(before.data.data(), before.data.size());
  bool before_frame_found = false;
  double start_s = NAN;
  while (std::getline(in, line)) {
    const auto j = nlohmann::json::parse(line);
    if (j["type"] == "drive" && j["drive"] == "master_pan") {
      last_true_m = j["true_rad"];
      last_enc_m = j["encoder_rad"];
      max_m = std::max(max_m, last_true_m);
    } else if (j["type"] == "drive" && j["drive"] == "slave_pan") {
      last_true_s = j["true_rad"];
    } else if (j["type"] == "frame" && j["camera"] == "master") {
      const auto h = j["hash"].get<std::uint64_t>();
      const double pan = j["gimbals"]["master"]["pan_rad"];
      if (h == after_hash) {
        after_frame_found = true;
        EXPECT_NEAR(pan, kMasterPanTarget, kSettledRad) << "pose of the frame the camera served";
        EXPECT_NEAR(j["gimbals"]["slave"]["pan_rad"].get<double>(), kSlavePanTarget, kSettledRad);
      }
      if (h == before_hash) {
        before_frame_found = true;
        EXPECT_NEAR(pan, 0.0, kSettledRad);
      }
      if (std::isnan(start_s)) start_s = j["t_s"];
    }
  }
  (void)command_ns;
  EXPECT_TRUE(before_frame_found) << "the frame served before the move is not in the truth file";
  EXPECT_TRUE(after_frame_found) << "the frame served after the move is not in the truth file";
  EXPECT_NEAR(last_true_m, master_enc, kSettledRad);
  EXPECT_NEAR(last_enc_m, master_enc, 1e-5) << "truth encoder = what CANopen reported";
  EXPECT_NEAR(last_true_s, slave_enc, kSettledRad);
  EXPECT_LT(max_m, kMasterPanTarget + 0.01) << "no overshoot recorded beyond the profile";
  std::remove(truth.c_str());
}

}  // namespace
}  // namespace ptz::sim
