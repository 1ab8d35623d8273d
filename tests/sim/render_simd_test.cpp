// The fast paths against their references: the renderer's SIMD paths (AVX2 warp and noise) against
// its scalar paths -- the same scenario rendered both ways gives the same bytes, frame for frame
// (Mono8 and BayerRG8, a width that is not a multiple of the 16-pixel segments, a slewing gimbal
// so that every frame warps) -- and the virtual run with the cameras on their own threads against
// the serial run (the same frame hashes in the same order).
#include <gtest/gtest.h>

#include <string>

#include "sim/inprocess.hpp"
#include "sim/rig_sim.hpp"
#include "sim/scenario.hpp"

namespace ptz::sim {
namespace {

std::string scenario_text(int width, int height, const std::string& format) {
  const std::string w = std::to_string(width), h = std::to_string(height);
  return R"(seed = 11
duration = 1.0
[rig]
latitude_deg = 47.0
longitude_deg = 8.0
height_m = 400.0
[rig.master]
position_m = [0.0, 0.0, 6.0]
initial_tilt_deg = -3.0
[rig.slave]
position_m = [2.0, 0.0, 6.0]
initial_tilt_deg = 25.0
[cameras.master]
width = )" + w + "\nheight = " + h + "\npixel_format = \"" + format + R"("
exposure_s = 0.01
[cameras.master.lens]
focal_length_px = 300.0
distortion = [-0.1, 0.01, 0.0, 0.0, 0.0]
[cameras.slave]
width = )" + w + "\nheight = " + h + "\npixel_format = \"" + format + R"("
[cameras.slave.lens]
focal_length_px = 200.0
[drives.master_pan]
gimbal = "master"
joint = "pan"
protocol = "canopen"
node_id = 1
max_velocity_deg_s = 60.0
max_acceleration_deg_s2 = 300.0
[drives.slave_tilt]
gimbal = "slave"
joint = "tilt"
protocol = "modbus"
unit_id = 1
min_deg = -45.0
max_deg = 45.0
max_velocity_deg_s = 60.0
max_acceleration_deg_s2 = 300.0
[world]
panorama_px_per_deg = 6.0
panorama_max_elevation_deg = 30.0
buildings = 10
trees = 20
[[targets]]
name = "car"
size_m = [4.5, 1.8, 1.5]
brightness = 0.05
waypoints = [ { t_s = 0.0, position_m = [-20.0, 60.0] }, { t_s = 1.0, position_m = [20.0, 60.0] } ]
)";
}

struct Frames {
  std::vector<std::vector<std::uint8_t>> bytes;
};

Frames render_all(const Scenario& s, bool simd, int frames_per_camera) {
  set_render_simd(simd);
  RigSim rig(s);
  Frames out;
  std::vector<std::unique_ptr<InProcessCamera>> cams;
  for (const auto& c : s.cameras) {
    cams.push_back(std::make_unique<InProcessCamera>(rig, c.name));
    cams.back()->configure();
    cams.back()->activate();
  }
  // Slew both gimbals through the whole run: every frame has a new pose.
  rig.drive("master_pan")->set_enabled(true);
  rig.drive("master_pan")->move_to(0.8, 0.0, 0.0);
  rig.drive("slave_tilt")->set_enabled(true);
  rig.drive("slave_tilt")->move_to(-0.7, 0.0, 0.0);
  drivers::Frame f;
  for (int k = 0; k < frames_per_camera; ++k) {
    for (auto& c : cams) {
      EXPECT_TRUE(c->take_latest(&f, 0).is_ok());
      out.bytes.push_back(f.data);
    }
  }
  set_render_simd(true);
  return out;
}

void expect_same(const Frames& a, const Frames& b) {
  ASSERT_EQ(a.bytes.size(), b.bytes.size());
  for (size_t i = 0; i < a.bytes.size(); ++i) {
    ASSERT_EQ(a.bytes[i].size(), b.bytes[i].size());
    size_t diff = 0, first = a.bytes[i].size();
    for (size_t p = 0; p < a.bytes[i].size(); ++p) {
      if (a.bytes[i][p] != b.bytes[i][p]) {
        ++diff;
        first = std::min(first, p);
      }
    }
    EXPECT_EQ(diff, 0u) << "frame " << i << ": " << diff << " pixels differ, first at byte "
                        << first;
  }
}

TEST(RenderSimd, Mono8SameBytesAsScalar) {
  const Scenario s = parse_scenario(scenario_text(256, 160, "Mono8"), "simd");
  expect_same(render_all(s, true, 6), render_all(s, false, 6));
}

TEST(RenderSimd, OddWidthAndBayerSameBytesAsScalar) {
  const Scenario s = parse_scenario(scenario_text(250, 120, "BayerRG8"), "simd");
  expect_same(render_all(s, true, 6), render_all(s, false, 6));
}

TEST(RenderSimd, SlewingFramesDiffer) {
  // The comparison above must see new poses: consecutive frames of one camera differ.
  const Scenario s = parse_scenario(scenario_text(256, 160, "Mono8"), "simd");
  const Frames f = render_all(s, true, 3);
  EXPECT_NE(f.bytes[0], f.bytes[2]);
  EXPECT_NE(f.bytes[1], f.bytes[3]);
}

VirtualRunResult virtual_run(const Scenario& s, bool parallel, bool simd) {
  set_render_simd(simd);
  RigSim rig(s);
  VirtualRunOptions o;
  o.duration_s = 0.4;
  o.parallel_cameras = parallel;
  const VirtualRunResult r = run_virtual(rig, o);
  set_render_simd(true);
  return r;
}

TEST(VirtualRun, ParallelCamerasGiveTheSerialFrames) {
  const Scenario s = parse_scenario(scenario_text(256, 160, "Mono8"), "parallel");
  const VirtualRunResult serial = virtual_run(s, false, true);
  const VirtualRunResult parallel = virtual_run(s, true, true);
  ASSERT_EQ(serial.frames, 2u * 12u);  // frames 0..11 of each camera have their mid-point <= 0.4 s
  ASSERT_EQ(parallel.frame_hashes.size(), serial.frame_hashes.size());
  for (size_t i = 0; i < serial.frame_hashes.size(); ++i) {
    EXPECT_EQ(parallel.frame_hashes[i], serial.frame_hashes[i]) << "frame " << i;
  }
  EXPECT_EQ(parallel.combined_hash, serial.combined_hash);
  EXPECT_DOUBLE_EQ(parallel.sim_time_s, serial.sim_time_s);
  // And the scalar serial run: the same frames again.
  EXPECT_EQ(virtual_run(s, false, false).combined_hash, serial.combined_hash);
}

}  // namespace
}  // namespace ptz::sim
