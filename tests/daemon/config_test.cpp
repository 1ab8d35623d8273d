// Start-up validation of ptztrackd's configuration: the shipped files load, and every kind of bad
// input stops with the key path and the reason.
#include "daemon/config.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "tests/daemon/shipped_config_fixture.hpp"

namespace ptz::daemon {
namespace {

namespace fs = std::filesystem;

class ConfigTest : public ShippedConfigTest {
 protected:
  void SetUp() override {
    prepare("sim.toml", {{"calibration.json", "{}"}, {"slave_intrinsics.yaml", "%YAML:1.0\n"}});
  }
};

TEST_F(ConfigTest, ShippedSimConfigLoads) {
  const Config c = load_config(write(text_));
  EXPECT_EQ(c.master.camera.width, 1280);
  EXPECT_EQ(c.slave.pan.protocol, "modbus");
  EXPECT_NEAR(c.slave.pan.max_velocity_rad_s, 90.0 * 3.14159265358979323846 / 180.0, 1e-12);
  EXPECT_TRUE(c.pointing.pan.wraps);  // -180..180 is a full turn
  EXPECT_FALSE(c.pointing.tilt.wraps);
  EXPECT_EQ(c.calibration_file, (dir_ / "cal" / "calibration.json").string());
  EXPECT_EQ(c.outputs.client.port, 2948);
}

TEST_F(ConfigTest, ShippedRigExampleIsValidApartFromItsFiles) {
  // The example names rig paths that do not exist here: the only complaint is the calibration file.
  try {
    load_config(fs::path(PTZ_SOURCE_DIR) / "config" / "rig.example.toml");
    FAIL() << "expected the missing calibration file to be reported";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("calibration.file: '/var/lib/ptztrack/calibration.json' "
                                         "does not exist"),
              std::string::npos)
        << e.what();
  }
}

TEST_F(ConfigTest, UnknownKeyNamesItsPath) {
  EXPECT_EQ(error_with("exposure_us = 4000\npacket_size = 8000\n\n[master.pan]",
                       "exposure_us = 4000\npacket_size = 8000\nexposure_ms = 4\n\n[master.pan]"),
            "master.camera.exposure_ms: unknown key");
  EXPECT_EQ(error_with("[service]", "[servce]"), "servce: unknown key");
}

TEST_F(ConfigTest, WrongTypeNamesExpectedType) {
  EXPECT_EQ(error_with("rate_hz = 250", "rate_hz = \"fast\""),
            "control.rate_hz: must be a number, not a string");
  EXPECT_EQ(error_with("node_id = 1", "node_id = 1.5"),
            "master.pan.node_id: must be an integer, not a float");
}

TEST_F(ConfigTest, OutOfRangeValues) {
  EXPECT_EQ(error_with("latitude_deg = 47.3769", "latitude_deg = 97.0"),
            "site.latitude_deg: 97 is out of range [-90, 90]");
  EXPECT_EQ(error_with("node_id = 2", "node_id = 200"),
            "master.tilt.node_id: 200 is out of range [1, 127]");
  EXPECT_EQ(error_with("protocol = \"canopen\"", "protocol = \"ethercat\""),
            "master.pan.protocol: 'ethercat' is not one of: canopen, modbus");
  EXPECT_EQ(error_with("packet_size = 8000", "packet_size = 100"),
            "master.camera.packet_size: must be 0 (negotiate) or at least 576 bytes");
  EXPECT_EQ(error_with("address = \"127.0.0.1\"\nport = 2948", "address = \"::1\"\nport = 2948"),
            "outputs.client.address: '::1' is not an IPv4 address");
  EXPECT_EQ(
      error_with("park_timeout_s = 10", "park_timeout_s = 10\nmax_drive_recoveries_per_hour = -1"),
      "service.max_drive_recoveries_per_hour: -1 is out of range [0, 60]");
}

TEST_F(ConfigTest, InconsistentLimits) {
  EXPECT_EQ(error_with("min_deg = -40\nmax_deg = 40\nmax_velocity_deg_s = 60",
                       "min_deg = 40\nmax_deg = -40\nmax_velocity_deg_s = 60"),
            "slave.tilt.min_deg: must be below max_deg");
  EXPECT_EQ(error_with("park_tilt_deg = 0", "park_tilt_deg = 80"),
            "service.park_pan_deg/park_tilt_deg: park position outside the slave's soft limits");
}

// The survey keys `ptztrack-calib pairs/check --config` read (optional; the daemon ignores them).
TEST_F(ConfigTest, CalibrationSurveyKeys) {
  const std::string intrinsics = "slave_intrinsics = \"cal/slave_intrinsics.yaml\"";
  EXPECT_FALSE(load_config(write(text_)).slave_base_survey_m.has_value());
  std::string text = text_;
  replace(
      &text, intrinsics,
      intrinsics + "\nslave_base_survey_m = [3.004, -0.006, 3]\nmaster_height_above_ground_m = 8");
  const Config c = load_config(write(text));
  ASSERT_TRUE(c.slave_base_survey_m.has_value());
  EXPECT_EQ((*c.slave_base_survey_m)[0], 3.004);
  EXPECT_EQ((*c.slave_base_survey_m)[2], 3.0);
  EXPECT_EQ(c.master_height_above_ground_m, 8.0);
  EXPECT_EQ(error_with(intrinsics, intrinsics + "\nslave_base_survey_m = [3, 0]"),
            "calibration.slave_base_survey_m: must have 3..3 elements, has 2");
  EXPECT_EQ(error_with(intrinsics, intrinsics + "\nslave_base_survey_m = [3, nan, 0]"),
            "calibration.slave_base_survey_m: must be 3 finite numbers within 1000 m");
  EXPECT_EQ(error_with(intrinsics, intrinsics + "\nslave_base_survey_m = [0, 0, 0.01]"),
            "calibration.slave_base_survey_m: must be at least 0.05 m from the master");
  EXPECT_EQ(error_with(intrinsics, intrinsics + "\nmaster_height_above_ground_m = -2"),
            "calibration.master_height_above_ground_m: -2 is out of range [0, 10000]");
}

// [tracking] is optional; its key reaches the tracker's options (realtime_loop.cpp).
TEST_F(ConfigTest, TrackingTable) {
  EXPECT_EQ(load_config(write(text_)).tracking.stationary_hold_s, 60.0);
  // The shipped file with a [tracking] table holding `line`.
  auto with = [&](const std::string& line) { return "[tracking]\n" + line + "\n\n[service]"; };
  for (const double s : {20.0, 0.0}) {
    std::string text = text_;
    replace(&text, "[service]", with("stationary_hold_s = " + std::to_string(s)));
    EXPECT_EQ(load_config(write(text)).tracking.stationary_hold_s, s);
  }
  EXPECT_EQ(error_with("[service]", with("stationary_hold_s = -1")),
            "tracking.stationary_hold_s: -1 is out of range [0, 3600]");
  EXPECT_EQ(error_with("[service]", with("stationary_hold_s = \"long\"")),
            "tracking.stationary_hold_s: must be a number, not a string");
  EXPECT_EQ(error_with("[service]", with("hold_s = 5")), "tracking.hold_s: unknown key");
}

TEST_F(ConfigTest, MissingKeyAndMissingCalibrationFile) {
  EXPECT_EQ(error_with("height_m = 480.0\n", ""), "site.height_m: missing required key");
  EXPECT_EQ(error_with("file = \"cal/calibration.json\"", "file = \"cal/none.json\""),
            "calibration.file: '" + (dir_ / "cal" / "none.json").string() +
                "' does not exist or is not a file");
}

// A first calibration (ptztrack-calib pairs --config) runs before any calibration file exists;
// the daemon on the same configuration refuses to start without one.
TEST_F(ConfigTest, ACalibrationSessionNeedsNoCalibrationFiles) {
  std::string text = text_;
  replace(&text, "file = \"cal/calibration.json\"", "file = \"cal/not_yet.json\"");
  replace(&text, "slave_intrinsics = \"cal/slave_intrinsics.yaml\"",
          "slave_intrinsics = \"cal/not_yet.yaml\"");
  const std::string path = write(text);
  EXPECT_THROW(load_config(path), ConfigError);
  const Config c = load_config(path, ConfigUse::kCalibrationSession);
  EXPECT_EQ(c.calibration_file, (dir_ / "cal" / "not_yet.json").string());
  EXPECT_EQ(c.slave_intrinsics_file, (dir_ / "cal" / "not_yet.yaml").string());
  EXPECT_EQ(c.master.camera.width, 1280);

  // Without the keys at all: loads for the session (the files stay unnamed), not for the daemon.
  text = text_;
  replace(&text, "file = \"cal/calibration.json\"", "");
  replace(&text, "slave_intrinsics = \"cal/slave_intrinsics.yaml\"", "");
  const std::string bare = write(text);
  EXPECT_TRUE(load_config(bare, ConfigUse::kCalibrationSession).calibration_file.empty());
  try {
    load_config(bare);
    FAIL() << "the daemon needs calibration.file";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("calibration.file: missing required key"),
              std::string::npos)
        << e.what();
  }
}

// Checked when loaded: the CoT sender starts after the rig moves, where an exception would end the
// daemon.
TEST_F(ConfigTest, CotAddressIsCheckedWhenLoaded) {
  EXPECT_EQ(error_with("cot_address = \"127.0.0.1:6969\"", "cot_address = \"127.0.0.1:-1\""),
            "outputs.cot_address: '127.0.0.1:-1' is not IPV4:PORT (a dotted-quad address, port "
            "1..65535)");
  EXPECT_NE(error_with("cot_address = \"127.0.0.1:6969\"", "cot_address = \"gw.local:6969\""), "");
  EXPECT_EQ(error_with("cot_address = \"127.0.0.1:6969\"", "cot_address = \"239.2.3.1:6969\""), "");
}

// Device addresses are parsed when the file is read (the hardware set-up's parsers), so that a
// damaged one stops the daemon before anything connects.
TEST_F(ConfigTest, DeviceAddressesAreParsedWhenLoaded) {
  const std::string can = "interface = \"udp:127.0.0.1:11898\"  # the simulator's";
  EXPECT_EQ(error_with(can, "interface = \"udp:127.0.0.1:inf\"  # the simulator's"),
            "master.pan.interface: 'udp:127.0.0.1:inf': port must be 1..65535");
  EXPECT_EQ(error_with(can, "interface = \"can/0\"  # the simulator's"),
            "master.pan.interface: 'can/0': not a SocketCAN interface name (1 to 15 characters) "
            "or udp:HOST:PORT");
  EXPECT_EQ(error_with(can, "interface = \"can0\"  # the simulator's"), "");
  const std::string modbus = "address = \"tcp:127.0.0.1:1502\"";
  EXPECT_EQ(error_with(modbus, "address = \"tcp::1502\""),
            "slave.pan.address: 'tcp::1502': expected tcp:HOST:PORT");
  EXPECT_EQ(error_with(modbus, "address = \"rtu:/dev/ttyUSB0:0\""),
            "slave.pan.address: 'rtu:/dev/ttyUSB0:0': expected rtu:/dev/DEVICE:BAUD");
  EXPECT_EQ(error_with(modbus, "address = \"udp:127.0.0.1:1502\""),
            "slave.pan.address: 'udp:127.0.0.1:1502': expected tcp:HOST:PORT or rtu:DEVICE:BAUD");
}

TEST_F(ConfigTest, SyntaxErrorNamesLineAndColumn) {
  std::string text = text_;
  replace(&text, "[control]", "[control");
  try {
    load_config(write(text));
    FAIL();
  } catch (const ConfigError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("ptztrackd.toml:"), std::string::npos) << msg;
    // "FILE:LINE:COLUMN: description"
    EXPECT_TRUE(std::isdigit(static_cast<unsigned char>(msg[msg.find(".toml:") + 6]))) << msg;
  }
}

TEST_F(ConfigTest, UnreadableFile) {
  EXPECT_THROW(load_config((dir_ / "missing.toml").string()), ConfigError);
}

}  // namespace
}  // namespace ptz::daemon
