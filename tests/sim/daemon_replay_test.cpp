// The simulated devices of a ptztrackd recording's replay, from its manifest: the shipped
// configurations map to the devices they name, and every missing or unservable value is refused
// naming the manifest and the key.
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include "sim/recording/daemon_replay.hpp"

namespace ptz::sim::recording {
namespace {

std::string read_text(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

const std::string kConfigDir = std::string(PTZ_SIM_SCENARIO_DIR) + "/../../config/";

// A manifest as ptztrackd writes it (daemon/realtime_loop.cpp, start_recorder).
nlohmann::json manifest(const std::string& config_toml, const std::string& master_device,
                        const std::string& slave_device) {
  nlohmann::json cameras = nlohmann::json::array();
  for (const auto& [name, device] : {std::pair{"master", master_device}, {"slave", slave_device}}) {
    cameras.push_back({{"name", name}, {"device", device}, {"width", 1280}, {"height", 800},
                       {"pixel_format", "Mono8"}, {"fps", 30.0}, {"exposure_s", 0.004}});
  }
  return {{"source", "ptztrackd"},
          {"start_ns", 1},
          {"config_file", "rig.toml"},
          {"config_toml", config_toml},
          {"cameras", cameras},
          {"axes", {"master_pan", "master_tilt", "slave_pan", "slave_tilt"}}};
}

std::string error_of(const nlohmann::json& m) {
  try {
    daemon_replay_rig(m, "R/manifest.json");
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

TEST(DaemonReplayRig, SimulatedRigConfigurationServesTheDevicesItNames) {
  const auto r = daemon_replay_rig(
      manifest(read_text(kConfigDir + "sim.toml"), "127.0.0.2", "127.0.0.3"), "R/manifest.json");
  ASSERT_EQ(r.scenario.cameras.size(), 2u);
  EXPECT_EQ(r.scenario.cameras[0].address, "127.0.0.2");
  EXPECT_EQ(r.scenario.cameras[1].address, "127.0.0.3");
  EXPECT_EQ(r.scenario.cameras[0].width, 1280);
  EXPECT_DOUBLE_EQ(r.scenario.cameras[1].frame_rate_hz, 30.0);
  ASSERT_EQ(r.scenario.drives.size(), 4u);
  const DriveSpec& mp = r.scenario.drives[0];
  EXPECT_EQ(mp.name, "master_pan");
  EXPECT_EQ(mp.protocol, DriveProtocol::kCanopen);
  EXPECT_EQ(mp.node_id, 1);
  EXPECT_EQ(mp.encoder_bits, 20);
  EXPECT_NEAR(mp.max_velocity_rad_s, 60.0 * M_PI / 180.0, 1e-12);
  const DriveSpec& st = r.scenario.drives[3];
  EXPECT_EQ(st.name, "slave_tilt");
  EXPECT_EQ(st.gimbal, GimbalRole::kSlave);
  EXPECT_EQ(st.joint, Joint::kTilt);
  EXPECT_EQ(st.protocol, DriveProtocol::kModbus);
  EXPECT_EQ(st.unit_id, 2);
  EXPECT_EQ(st.modbus_port, 1502);
  EXPECT_EQ(st.modbus_profile, "plain_position");
  EXPECT_EQ(st.encoder_bits, 22);
  EXPECT_NEAR(st.min_rad, -40.0 * M_PI / 180.0, 1e-12);
  ASSERT_TRUE(r.can_hub.has_value());
  EXPECT_EQ(r.can_hub->hub_address, "127.0.0.1");
  EXPECT_EQ(r.can_hub->hub_port, 11898);
  EXPECT_TRUE(r.notes.empty());
}

TEST(DaemonReplayRig, RigConfigurationIsServedOnLoopbackWithNotes) {
  const auto r = daemon_replay_rig(manifest(read_text(kConfigDir + "rig.example.toml"),
                                            "Basler-22334455", "Basler-22334466"),
                                   "R/manifest.json");
  EXPECT_EQ(r.scenario.cameras[0].address, kReplayMasterAddress);
  EXPECT_EQ(r.scenario.cameras[0].serial, "Basler-22334455");
  EXPECT_EQ(r.scenario.cameras[1].address, kReplaySlaveAddress);
  EXPECT_FALSE(r.can_hub.has_value());  // can0 on the rig: the default hub
  EXPECT_EQ(r.scenario.drives[2].modbus_transport, "rtu");
  std::string all;
  for (const auto& n : r.notes) all += n + "\n";
  EXPECT_NE(all.find("Basler-22334455"), std::string::npos) << all;
  EXPECT_NE(all.find("can0"), std::string::npos) << all;
  EXPECT_NE(all.find("/dev/ttyUSB0"), std::string::npos) << all;
}

TEST(DaemonReplayRig, BadManifestsAreRefusedNamingTheKey) {
  const std::string good = read_text(kConfigDir + "sim.toml");
  ASSERT_EQ(error_of(manifest(good, "127.0.0.2", "127.0.0.3")), "");

  auto m = manifest(good, "127.0.0.2", "127.0.0.3");
  m.erase("config_toml");
  EXPECT_EQ(error_of(m), "R/manifest.json: config_toml: missing");

  m = manifest("[master.camera\nwidth = 3", "127.0.0.2", "127.0.0.3");
  EXPECT_NE(error_of(m).find("R/manifest.json: config_toml: "), std::string::npos) << error_of(m);

  std::string no_tilt = good;
  no_tilt.replace(no_tilt.find("[slave.tilt]"), 12, "[slave.tiltx]");
  EXPECT_EQ(error_of(manifest(no_tilt, "127.0.0.2", "127.0.0.3")),
            "R/manifest.json: config_toml: [slave.tilt]: missing (replay needs every pan and "
            "tilt axis)");

  std::string bad_protocol = good;
  bad_protocol.replace(bad_protocol.find("protocol = \"canopen\""), 20, "protocol = \"ethercat\"");
  EXPECT_NE(error_of(manifest(bad_protocol, "127.0.0.2", "127.0.0.3"))
                .find("[master.pan].protocol: expected \"canopen\" or \"modbus\", got \"ethercat\""),
            std::string::npos);

  std::string bad_port = good;
  bad_port.replace(bad_port.find("tcp:127.0.0.1:1502"), 18, "tcp:127.0.0.1:http");
  EXPECT_NE(error_of(manifest(bad_port, "127.0.0.2", "127.0.0.3"))
                .find("[slave.pan].address: expected tcp:HOST:PORT"),
            std::string::npos);

  m = manifest(good, "127.0.0.2", "127.0.0.3");
  m["cameras"][1]["pixel_format"] = "YUV422";
  EXPECT_EQ(error_of(m), "R/manifest.json: cameras[1].pixel_format: expected Mono8 or BayerRG8, "
                         "got \"YUV422\"");
  m = manifest(good, "127.0.0.2", "127.0.0.3");
  m["cameras"].erase(1);
  EXPECT_EQ(error_of(m), "R/manifest.json: cameras: expected the master and the slave camera");
  m = manifest(good, "127.0.0.2", "127.0.0.3");
  m["axes"][3] = "slave_zoom";
  EXPECT_EQ(error_of(m), "R/manifest.json: axes[3]: expected \"slave_tilt\"");
}

}  // namespace
}  // namespace ptz::sim::recording
