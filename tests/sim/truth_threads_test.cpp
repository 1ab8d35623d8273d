// Ground truth written from the fake cameras' threads while the drive loop (and the other camera)
// step the rig: the regression test of the intermittent ptztrack-sim crash (SIGSEGV / SIGBUS in
// std::deque iterator arithmetic). TruthWriter::write_frame used to look the gimbal poses
// up in the rig's joint history without its mutex while another thread pushed and popped it; now
// the caller samples the joints under the mutex (sample_gimbal_joints) and the writer only applies
// the immutable kinematics.
#include <gtest/gtest.h>
#include <unistd.h>

#include <nlohmann/json.hpp>

#include <atomic>
#include <cstdio>
#include <fstream>
#include <string>
#include <thread>

#include "sim/rig_sim.hpp"
#include "sim/scenario.hpp"
#include "sim/truth.hpp"

namespace ptz::sim {
namespace {

Scenario default_scenario() { return load_scenario(std::string(PTZ_SIM_SCENARIO_DIR) + "/default.toml"); }

std::string temp_path(const std::string& tag) {
  return "/tmp/ptz_truth_" + tag + "_" + std::to_string(getpid()) + ".jsonl";
}

TEST(TruthThreads, FramePosesAreTheJointsSampledByTheCaller) {
  RigSim rig(default_scenario(), RigSim::DrivesOnly{});
  rig.advance_to(1.0);
  const auto sampled = sample_gimbal_joints(rig, 0.5);
  EXPECT_DOUBLE_EQ(sampled[0].pan_rad, rig.joints_at(GimbalRole::kMaster, 0.5).pan_rad);
  EXPECT_DOUBLE_EQ(sampled[1].tilt_rad, rig.joints_at(GimbalRole::kSlave, 0.5).tilt_rad);
  const std::string path = temp_path("poses");
  {
    TruthWriter truth(path, rig.scenario());
    FrameTruthRecord r;
    r.camera = "master";
    r.t_mid_s = 0.5;
    // Not what the history holds at 0.5 s: the writer must report these, not look them up.
    r.gimbal_joints = {core::JointAngles{0.3, -0.1}, core::JointAngles{0.5, 0.2}};
    truth.write_frame(r, rig);
    truth.flush();
  }
  std::ifstream in(path);
  std::string header, line;
  ASSERT_TRUE(std::getline(in, header));
  ASSERT_TRUE(std::getline(in, line));
  const auto j = nlohmann::json::parse(line);
  EXPECT_DOUBLE_EQ(j["gimbals"]["master"]["pan_rad"].get<double>(), 0.3);
  EXPECT_DOUBLE_EQ(j["gimbals"]["master"]["tilt_rad"].get<double>(), -0.1);
  EXPECT_DOUBLE_EQ(j["gimbals"]["slave"]["pan_rad"].get<double>(), 0.5);
  EXPECT_DOUBLE_EQ(j["gimbals"]["slave"]["tilt_rad"].get<double>(), 0.2);
  std::remove(path.c_str());
}

// The fake camera's pattern (sim/fake_camera.cpp): sample under the mutex, write outside it, while
// another thread steps the drives 1 ms at a time under the mutex (deque push_back / pop_front of
// the 2 s history). The old unlocked look-up crashed this within a second (3 of 3 runs under ASan,
// SIGBUS / SIGSEGV in _Deque_iterator::operator+=); now it must run clean (also under ASan/TSan).
TEST(TruthThreads, FrameTruthWhileTheDrivesStep) {
  RigSim rig(default_scenario(), RigSim::DrivesOnly{});
  const std::string path = temp_path("threads");
  TruthWriter truth(path, rig.scenario());
  constexpr int kSteps = 200'000;  // 200 s of scenario time: the history wraps its deque many times
  std::atomic<bool> done{false};
  std::atomic<double> now_s{0.0};
  std::thread stepper([&] {
    for (int i = 1; i <= kSteps; ++i) {
      std::lock_guard lock(rig.mutex());
      rig.advance_to(i * RigSim::kStepS);
      now_s.store(i * RigSim::kStepS);
    }
    done = true;
  });
  std::uint64_t writes = 0;
  while (!done.load()) {
    FrameTruthRecord r;
    r.camera = "master";
    r.t_mid_s = now_s.load() - 0.002;
    {
      std::lock_guard lock(rig.mutex());
      r.gimbal_joints = sample_gimbal_joints(rig, r.t_mid_s);
    }
    truth.write_frame(r, rig);
    ++writes;
  }
  stepper.join();
  truth.flush();
  EXPECT_GT(writes, 10u);
  std::remove(path.c_str());
}

}  // namespace
}  // namespace ptz::sim
