// The zoom loop's configuration (config/sim-zoom.toml): `slave.zoom` in encoder counts, `[zoom]`
// with its command rate, `calibration.slave_zoom_lens`; bad input names the key path. And the zoom
// lens file the daemon reads (zoom_lens.json): loaded into the pipeline models, errors named.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "calibration/zoom_lens_file.hpp"
#include "daemon/config.hpp"
#include "daemon/rig_models.hpp"
#include "tests/daemon/shipped_config_fixture.hpp"

namespace ptz::daemon {
namespace {

namespace fs = std::filesystem;

class ZoomConfigTest : public ShippedConfigTest {
 protected:
  void SetUp() override {
    prepare("sim-zoom.toml", {{"calibration.json", "{}"},
                              {"slave_intrinsics.yaml", "%YAML:1.0\n"},
                              {"slave_zoom_lens.json", "{}"}});
  }
};

TEST_F(ZoomConfigTest, ShippedSimZoomConfigLoads) {
  const Config c = load_config(write(text_));
  ASSERT_TRUE(c.slave.zoom.has_value());
  EXPECT_TRUE(c.slave.zoom->counts);
  EXPECT_EQ(c.slave.zoom->unit_id, 3);
  EXPECT_DOUBLE_EQ(c.slave.zoom->min_rad, 0.0);
  EXPECT_DOUBLE_EQ(c.slave.zoom->max_rad, 20860.0);
  EXPECT_DOUBLE_EQ(c.slave.zoom->max_velocity_rad_s, 5215.0);
  ASSERT_TRUE(c.zoom.has_value());
  EXPECT_TRUE(c.zoom_loop());
  EXPECT_DOUBLE_EQ(c.zoom->policy.target_size_fraction, 0.06);
  EXPECT_DOUBLE_EQ(c.zoom->policy.image_width_px, 1280.0);
  EXPECT_DOUBLE_EQ(c.zoom->command_rate_hz, 10.0);
  EXPECT_EQ(c.slave_zoom_lens_file, (dir_ / "cal" / "slave_zoom_lens.json").string());
}

TEST_F(ZoomConfigTest, WithoutZoomSectionsNoZoomLoop) {
  // config/sim.toml: no slave.zoom, no [zoom], no zoom lens.
  const Config c = load_config(write(shipped("sim.toml")));
  EXPECT_FALSE(c.slave.zoom.has_value());
  EXPECT_FALSE(c.zoom.has_value());
  EXPECT_FALSE(c.zoom_loop());
  EXPECT_TRUE(c.slave_zoom_lens_file.empty());
}

TEST_F(ZoomConfigTest, BadZoomInputNamesTheKey) {
  EXPECT_EQ(error_with("slave_zoom_lens = \"cal/slave_zoom_lens.json\"\n", ""),
            "calibration.slave_zoom_lens: required when [zoom] and slave.zoom are configured (the "
            "zoom lens model maps focal length to zoom position; ptztrack-calib zoom writes "
            "zoom_lens.json)");
  EXPECT_EQ(error_with("slave_zoom_lens = \"cal/slave_zoom_lens.json\"",
                       "slave_zoom_lens = \"cal/none.json\""),
            "calibration.slave_zoom_lens: '" + (dir_ / "cal" / "none.json").string() +
                "' does not exist or is not a file");
  EXPECT_EQ(error_with("min = 0\nmax = 20860", "min = 20860\nmax = 0"),
            "slave.zoom.min: must be below max");
  EXPECT_EQ(error_with("max_velocity_per_s = 5215", "max_velocity_deg_s = 5215"),
            "slave.zoom.max_velocity_per_s: missing required key");
  EXPECT_EQ(error_with("unit_id = 3\nprofile = \"plain_position\"\nmin = 0",
                       "unit_id = 3\nprofile = \"plain_position\"\nmin_deg = 0\nmin = 0"),
            "slave.zoom.min_deg: unknown key");
  EXPECT_EQ(error_with("protocol = \"modbus\"\naddress = \"tcp:127.0.0.1:1502\"\nunit_id = 3",
                       "protocol = \"canopen\"\naddress = \"tcp:127.0.0.1:1502\"\nunit_id = 3"),
            "slave.zoom.protocol: a zoom axis must be a Modbus lens motor (CANopen zoom axes are "
            "not supported in this version)");
  EXPECT_EQ(error_with("command_rate_hz = 10", "command_rate_hz = 1000"),
            "zoom.command_rate_hz: 1000 is out of range [0.5, 100]");
  EXPECT_EQ(error_with("min_focal_px = 2200", "min_focal_px = 20000"),
            "zoom.min_focal: must be > 0 and below max_focal");
}

TEST_F(ZoomConfigTest, ZoomLensFileLoadsAndErrorsNameTheKey) {
  const fs::path lens = dir_ / "cal" / "lens.json";
  auto error_of = [&](const std::string& text) -> std::string {
    std::ofstream(lens) << text;
    try {
      calibration::load_zoom_lens(lens.string());
    } catch (const std::runtime_error& e) {
      return e.what();
    }
    return "";
  };
  const std::string good = R"({"format": "ptztrack-zoom-lens", "version": 1, "width": 1280,
    "height": 800, "steps": [
      {"zoom_encoder": 0, "fx": 2200, "fy": 2200, "cx": 639.5, "cy": 399.5, "k1": -0.05},
      {"zoom_encoder": 20860, "fx": 9000, "fy": 9000, "cx": 650.5, "cy": 392.5, "k1": 0.02}]})";
  ASSERT_EQ(error_of(good), "");
  const auto model = calibration::load_zoom_lens(lens.string());
  EXPECT_EQ(model->width(), 1280);
  EXPECT_NEAR(model->intrinsics_at(20860)->pinhole.fx, 9000.0, 1e-6);
  EXPECT_NEAR(*model->zoom_for_focal(2200.0), 0.0, 1e-3);
  const std::string p = lens.string() + ": ";
  EXPECT_EQ(error_of("{\"format\": \"other\"}"),
            p + "format: expected \"ptztrack-zoom-lens\" (ptztrack-calib zoom's zoom_lens.json)");
  // The good file with `from` (which must occur in it) replaced by `to`.
  auto edited = [&](const std::string& from, const std::string& to) {
    std::string text = good;
    const size_t at = text.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    return at == std::string::npos ? text : text.replace(at, from.size(), to);
  };
  EXPECT_EQ(error_of(edited("\"fx\": 9000, ", "")), p + "steps[1].fx: missing");
  EXPECT_EQ(error_of(edited("\"fx\": 2200", "\"fx\": \"big\"")), p + "steps[0].fx: not a number");
  EXPECT_EQ(error_of(edited("\"cx\": 650.5", "\"cx\": 4000")),
            p + "steps[1].cx: 4000 is outside [-1280, 2560]");
  EXPECT_EQ(error_of(edited("\"width\": 1280,", "")), p + "width: missing");
  EXPECT_NE(error_of("not json").find(p + "not valid JSON"), std::string::npos);
}

}  // namespace
}  // namespace ptz::daemon
