// Pure parts of the Aravis camera backend: options validation, the rmem_max advice, 16-bit frame id
// unwrapping, and the Bayer helpers (green plane for tracking, debayer for display).
#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <string>
#include <unistd.h>

#include "drivers/aravis/aravis_camera.hpp"
#include "drivers/aravis/bayer.hpp"

namespace ptz::drivers::aravis {
namespace {

AravisCameraOptions valid() {
  AravisCameraOptions o;
  o.name = "master";
  o.serial = "GV01";
  return o;
}

void expect_rejected(const AravisCameraOptions& o, const std::string& key) {
  try {
    o.check();
    ADD_FAILURE() << "accepted a bad " << key;
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("camera.master." + key), std::string::npos) << e.what();
  }
}

TEST(AravisCameraOptions, DefaultsWithADeviceAreValid) { EXPECT_NO_THROW(valid().check()); }

TEST(AravisCameraOptions, BadValuesNameTheirKey) {
  AravisCameraOptions o = valid();
  o.serial.clear();
  expect_rejected(o, "device_id");
  o = valid();
  o.packet_size_bytes = 100;
  expect_rejected(o, "packet_size_bytes");
  o = valid();
  o.n_buffers = 2;
  expect_rejected(o, "n_buffers");
  o = valid();
  o.exposure_s = 0.1;  // longer than 1/30 s
  expect_rejected(o, "exposure_s");
  o = valid();
  o.reconnect_max_backoff_s = 0.01;
  expect_rejected(o, "reconnect_max_backoff_s");
  o = valid();
  o.region_width = -1;
  expect_rejected(o, "region");
  o = valid();
  o.trigger.mode = TriggerMode::kHardware;
  o.trigger.source.clear();
  expect_rejected(o, "trigger.source");
  o = valid();
  o.frame_retention_s = 0.001;
  expect_rejected(o, "frame_retention_s");
}

TEST(RmemMaxWarning, WarnsWithTheSysctlFixOnlyWhenTooSmall) {
  const std::string path = "/tmp/ptz_rmem_test_" + std::to_string(getpid());
  std::ofstream(path) << 212992 << "\n";
  const auto warning = rmem_max_warning("slave", 4194304, path);
  ASSERT_TRUE(warning.has_value());
  EXPECT_NE(warning->find("slave"), std::string::npos);
  EXPECT_NE(warning->find("212992"), std::string::npos);
  EXPECT_NE(warning->find("sysctl -w net.core.rmem_max=4194304"), std::string::npos) << *warning;
  EXPECT_FALSE(rmem_max_warning("slave", 100000, path).has_value());
  EXPECT_FALSE(rmem_max_warning("slave", 4194304, path + ".absent").has_value());
  std::remove(path.c_str());
}

TEST(FrameIdUnwrapper, ExtendsSixteenBitIdsMonotonically) {
  FrameIdUnwrapper u;
  EXPECT_EQ(u.unwrap(65533), 65533u);
  EXPECT_EQ(u.unwrap(65535), 65535u);
  EXPECT_EQ(u.unwrap(1), 65536u) << "0 is skipped: 65535 is followed by 1";
  EXPECT_EQ(u.unwrap(3), 65538u) << "a gap stays a gap";
  EXPECT_EQ(u.unwrap(40000), 105535u);
  EXPECT_EQ(u.unwrap(2), 131072u);  // second wrap: 2 + 2 * 65535
  EXPECT_EQ(u.unwrap(1ull << 40), 1ull << 40) << "64-bit ids pass through";
  u.reset();
  EXPECT_EQ(u.unwrap(7), 7u);
}

TEST(Bayer, GreenHalfPlaneAveragesTheTwoGreensOfEachCell) {
  // 4x2 RGGB: R G R G / G B G B with distinct values.
  const std::vector<std::uint8_t> raw = {10, 100, 20, 50,  //
                                         200, 30, 60, 40};
  std::vector<std::uint8_t> green;
  bayer_rg8_green_half(raw.data(), 4, 2, &green);
  ASSERT_EQ(green.size(), 2u);
  EXPECT_EQ(green[0], 150);  // (100 + 200) / 2
  EXPECT_EQ(green[1], 55);   // (50 + 60) / 2
}

TEST(Bayer, DebayerOfAUniformColourGivesThatColourEverywhere) {
  constexpr int kW = 8, kH = 6;
  constexpr std::uint8_t kR = 200, kG = 120, kB = 40;
  std::vector<std::uint8_t> raw(kW * kH);
  for (int y = 0; y < kH; ++y) {
    for (int x = 0; x < kW; ++x) {
      const bool ox = x & 1, oy = y & 1;
      raw[y * kW + x] = (!oy && !ox) ? kR : (oy && ox) ? kB : kG;
    }
  }
  std::vector<std::uint8_t> rgb;
  bayer_rg8_to_rgb(raw.data(), kW, kH, &rgb);
  ASSERT_EQ(rgb.size(), static_cast<std::size_t>(kW * kH * 3));
  for (int i = 0; i < kW * kH; ++i) {
    EXPECT_EQ(rgb[3 * i], kR) << i;
    EXPECT_EQ(rgb[3 * i + 1], kG) << i;
    EXPECT_EQ(rgb[3 * i + 2], kB) << i;
  }
  Frame frame;
  frame.width = kW;
  frame.height = kH;
  frame.format = PixelFormat::kBayerRG8;
  frame.data = raw;
  std::vector<std::uint8_t> plane;
  int w = 0, h = 0;
  ASSERT_TRUE(tracking_plane(frame, &plane, &w, &h));
  EXPECT_EQ(w, kW / 2);
  EXPECT_EQ(h, kH / 2);
  for (std::uint8_t g : plane) EXPECT_EQ(g, kG);
  frame.format = PixelFormat::kMono8;
  ASSERT_TRUE(tracking_plane(frame, &plane, &w, &h));
  EXPECT_EQ(plane, raw);
  frame.data.clear();
  EXPECT_FALSE(tracking_plane(frame, &plane, &w, &h));
}

}  // namespace
}  // namespace ptz::drivers::aravis
