// The slave's zoom drive (`[drives.X]` with joint "zoom"): parsed in zoom-table units and checked
// against the lens, moved by DriveDynamics with its rate limit, and the slave rendered through the
// zoom-table row at the drive's position, frame by frame; truth frames carry "slave_zoom".
// Without a zoom drive nothing of this is active (the renderer never changes its lens).
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <sstream>
#include <string>

#include "sim/recording/daemon_replay.hpp"
#include "sim/rig_sim.hpp"
#include "sim/scenario.hpp"
#include "sim/truth.hpp"

namespace ptz::sim {
namespace {

const std::string kScenarios = PTZ_SIM_SCENARIO_DIR;

// Small: 256x192 cameras; the slave has a two-row zoom table, `drive` is appended.
std::string zoom_scenario(const std::string& drive, const std::string& slave_lens = "") {
  return std::string(R"(seed = 3
duration = 2.0
[rig]
latitude_deg = 47.0
longitude_deg = 8.0
height_m = 400.0
[rig.master]
position_m = [0.0, 0.0, 6.0]
[rig.slave]
position_m = [2.0, 0.0, 6.0]
[cameras.master]
width = 256
height = 192
[cameras.master.lens]
focal_length_px = 250.0
[cameras.slave]
width = 256
height = 192
)") + (slave_lens.empty() ? R"([cameras.slave.lens]
zoom = 0.25
[[cameras.slave.lens.zoom_table]]
zoom = 0.0
focal_length_px = 300.0
[[cameras.slave.lens.zoom_table]]
zoom = 1.0
focal_length_px = 1500.0
principal_point_offset_px = [4.0, -2.0]
)"
                                                    : slave_lens) +
         R"([world]
panorama_px_per_deg = 6.0
buildings = 5
trees = 5
)" + drive;
}

const std::string kZoomDrive = R"([drives.slave_zoom]
gimbal = "slave"
joint = "zoom"
protocol = "modbus"
unit_id = 3
min = 0.0
max = 1.0
max_velocity_per_s = 0.5
max_acceleration_per_s2 = 2.0
)";

std::string error_of(const std::string& text) {
  try {
    parse_scenario(text, "zoom");
  } catch (const ScenarioError& e) {
    return e.what();
  }
  return "";
}

TEST(ZoomDrive, ParsedInZoomUnitsForTheSlave) {
  const Scenario s = parse_scenario(zoom_scenario(kZoomDrive), "zoom");
  const DriveSpec* z = s.drive_for(GimbalRole::kSlave, Joint::kZoom);
  ASSERT_NE(z, nullptr);
  EXPECT_EQ(z->name, "slave_zoom");
  EXPECT_DOUBLE_EQ(z->min_rad, 0.0);
  EXPECT_DOUBLE_EQ(z->max_rad, 1.0);
  EXPECT_DOUBLE_EQ(z->max_velocity_rad_s, 0.5);
  EXPECT_STREQ(to_string(Joint::kZoom), "zoom");
  // The shipped zoom scenario: the default one plus a Modbus zoom drive on the slave's link.
  const Scenario shipped = load_scenario(kScenarios + "/zoom.toml");
  const DriveSpec* sz = shipped.drive_for(GimbalRole::kSlave, Joint::kZoom);
  ASSERT_NE(sz, nullptr);
  EXPECT_EQ(sz->protocol, shipped.drive_for(GimbalRole::kSlave, Joint::kPan)->protocol);
  EXPECT_EQ(load_scenario(kScenarios + "/default.toml").drive_for(GimbalRole::kSlave, Joint::kZoom),
            nullptr);
}

TEST(ZoomDrive, BadZoomDrivesNameTheKey) {
  std::string master = kZoomDrive;
  master.replace(master.find("gimbal = \"slave\""), 16, "gimbal = \"master\"");
  EXPECT_NE(error_of(zoom_scenario(master)).find("drives.slave_zoom.gimbal: a zoom drive belongs to the slave"),
            std::string::npos)
      << error_of(zoom_scenario(master));
  std::string wide = kZoomDrive;
  wide.replace(wide.find("max = 1.0"), 9, "max = 2.0");
  EXPECT_NE(error_of(zoom_scenario(wide)).find("drives.slave_zoom.min: zoom travel [0, 2] outside"),
            std::string::npos)
      << error_of(zoom_scenario(wide));
  const std::string fixed = "[cameras.slave.lens]\nfocal_length_px = 900.0\n";
  EXPECT_NE(error_of(zoom_scenario(kZoomDrive, fixed)).find("drives.slave_zoom.joint: the slave lens has a fixed"),
            std::string::npos)
      << error_of(zoom_scenario(kZoomDrive, fixed));
  std::string degrees = kZoomDrive;
  degrees.replace(degrees.find("min = 0.0"), 9, "min_deg = 0.0");
  EXPECT_NE(error_of(zoom_scenario(degrees)).find("drives.slave_zoom.min: missing required key"),
            std::string::npos)
      << error_of(zoom_scenario(degrees));
}

TEST(ZoomDrive, RateLimitedMoveRendersThroughTheZoomRowAtThePosition) {
  RigSim rig(parse_scenario(zoom_scenario(kZoomDrive), "zoom"));
  const size_t slave = static_cast<size_t>(rig.camera_index("slave"));
  const size_t master = static_cast<size_t>(rig.camera_index("master"));
  ASSERT_NE(rig.zoom_drive(slave), nullptr);
  EXPECT_EQ(rig.zoom_drive(master), nullptr);
  DriveDynamics* zoom = rig.drive("slave_zoom");
  ASSERT_NE(zoom, nullptr);
  EXPECT_NEAR(zoom->true_position_rad(), 0.25, 1e-12) << "starts at cameras.slave.lens.zoom";
  zoom->set_enabled(true);
  zoom->move_to(0.75, 0.0, 0.0);
  std::vector<std::uint8_t> image(256 * 192);
  std::vector<TargetTruth> truth;
  rig.advance_to(0.5);
  rig.render(slave, 0.5, 0, image.data(), &truth);
  const double z_half = rig.zoom_at(GimbalRole::kSlave, 0.5);
  // 0.5 s at <= 0.5/s, accelerating at 2/s^2 from rest: well short of the goal.
  EXPECT_GT(z_half, 0.3);
  EXPECT_LT(z_half, 0.25 + 0.5 * 0.5);
  const double f_half = 300.0 + z_half * 1200.0;
  EXPECT_NEAR(rig.renderer(slave).model().pinhole().fx, f_half, 1e-9);
  EXPECT_NEAR(rig.renderer(slave).model().pinhole().cx, 127.5 + 4.0 * z_half, 1e-9);
  rig.advance_to(2.0);
  rig.render(slave, 2.0, 1, image.data(), &truth);
  EXPECT_NEAR(rig.zoom_at(GimbalRole::kSlave, 2.0), 0.75, 1e-3) << "arrived";
  EXPECT_NEAR(rig.renderer(slave).model().pinhole().fx, 300.0 + 0.75 * 1200.0, 1.5);
  ASSERT_TRUE(sample_slave_zoom(rig, 2.0).has_value());
  EXPECT_NEAR(*sample_slave_zoom(rig, 2.0), 0.75, 1e-3);
  // Frames at another zoom differ.
  std::vector<std::uint8_t> other(image.size());
  zoom->move_to(0.0, 0.0, 0.0);
  rig.advance_to(4.5);
  rig.render(slave, 4.5, 1, other.data(), &truth);
  EXPECT_NE(frame_hash(image.data(), image.size()), frame_hash(other.data(), other.size()));
}

TEST(ZoomDrive, WithoutTheDriveTheLensStaysAtItsZoom) {
  RigSim rig(parse_scenario(zoom_scenario(""), "zoom"));
  const size_t slave = static_cast<size_t>(rig.camera_index("slave"));
  EXPECT_EQ(rig.zoom_drive(slave), nullptr);
  EXPECT_FALSE(sample_slave_zoom(rig, 0.0).has_value());
  std::vector<std::uint8_t> image(256 * 192);
  std::vector<TargetTruth> truth;
  rig.advance_to(1.0);
  rig.render(slave, 1.0, 0, image.data(), &truth);
  EXPECT_NEAR(rig.renderer(slave).model().pinhole().fx, 300.0 + 0.25 * 1200.0, 1e-9);
}

// A ptztrackd recording of the zoom loop (axes[4] "slave_zoom", counts) replays with the lens
// motor of its [slave.zoom]: a Modbus zoom drive whose unit is 2 pi / counts_per_rev counts.
TEST(ZoomDrive, DaemonRecordingWithTheZoomAxisReplaysItsLensMotor) {
  std::ifstream in(kScenarios + "/../../config/sim-zoom.toml");
  std::stringstream config;
  config << in.rdbuf();
  nlohmann::json cameras = nlohmann::json::array();
  for (const char* name : {"master", "slave"}) {
    cameras.push_back({{"name", name}, {"device", name == std::string("master") ? "127.0.0.2" : "127.0.0.3"},
                       {"width", 1280}, {"height", 800}, {"pixel_format", "Mono8"}, {"fps", 30.0},
                       {"exposure_s", 0.004}});
  }
  nlohmann::json m = {{"source", "ptztrackd"}, {"start_ns", 1}, {"config_file", "sim-zoom.toml"},
                      {"config_toml", config.str()}, {"cameras", cameras},
                      {"axes", {"master_pan", "master_tilt", "slave_pan", "slave_tilt", "slave_zoom"}}};
  const auto r = recording::daemon_replay_rig(m, "R/manifest.json");
  ASSERT_EQ(r.scenario.drives.size(), 5u);
  ASSERT_EQ(r.axis_scale.size(), 5u);
  const DriveSpec& z = r.scenario.drives[4];
  EXPECT_EQ(z.name, "slave_zoom");
  EXPECT_EQ(z.joint, Joint::kZoom);
  EXPECT_EQ(z.protocol, DriveProtocol::kModbus);
  EXPECT_EQ(z.unit_id, 3);
  EXPECT_EQ(z.modbus_port, 1502);
  const double unit = 2.0 * M_PI / 131072.0;  // plain_position
  EXPECT_DOUBLE_EQ(r.axis_scale[0], 1.0);
  EXPECT_DOUBLE_EQ(r.axis_scale[4], unit);
  EXPECT_NEAR(z.max_rad, 20860.0 * unit, 1e-12);
  // Without [slave.zoom] in the configuration, or a fifth axis of another name: refused by key.
  nlohmann::json plain = m;
  std::ifstream sim_in(kScenarios + "/../../config/sim.toml");
  std::stringstream sim;
  sim << sim_in.rdbuf();
  plain["config_toml"] = sim.str();
  try {
    recording::daemon_replay_rig(plain, "R/manifest.json");
    ADD_FAILURE();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("R/manifest.json: config_toml: [slave.zoom]: missing"),
              std::string::npos)
        << e.what();
  }
  nlohmann::json other = m;
  other["axes"][4] = "slave_focus";
  try {
    recording::daemon_replay_rig(other, "R/manifest.json");
    ADD_FAILURE();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("axes[4]: expected \"slave_zoom\""), std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace ptz::sim
