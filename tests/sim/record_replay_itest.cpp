// Integration: ptztrack-sim --record DIR records a short real-time run (both cameras as served,
// every drive sample, truth, scenario) while the daemon's drivers move master_pan over CANopen and
// slave_pan over Modbus and stream both cameras; ptztrack-sim --replay DIR then serves it again
// through the same fake GigE Vision cameras and CANopen/Modbus drives. Checked: every frame served on
// replay is byte-identical to a recorded one (and most recorded frames come back), the encoders read
// over the protocols lie on the recorded path (commands are logged, not obeyed), and a truncated
// recording replays up to the damage and says where it stopped (file, offset, last frames).
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <filesystem>
#include <map>
#include <memory>
#include <numbers>
#include <set>
#include <string>
#include <thread>

#include "drivers/aravis/aravis_camera.hpp"
#include "drivers/canopen/canopen_axis.hpp"
#include "drivers/canopen/canopen_bus.hpp"
#include "drivers/canopen/udp_transport.hpp"
#include "drivers/modbus/modbus_axis.hpp"
#include "drivers/modbus/modbus_link.hpp"
#include "drivers/modbus/register_map.hpp"
#include "sim/recording/reader.hpp"
#include "sim/truth.hpp"
#include "tests/sim/sim_process.hpp"

namespace ptz::sim {
namespace {

using namespace ptz::sim::testing;
namespace dc = drivers::canopen;
namespace dm = drivers::modbus;
namespace fs = std::filesystem;
using drivers::AxisState;
using drivers::Frame;

constexpr drivers::TimeNs kTakeTimeoutNs = 500'000'000;
constexpr double kCanopenCountRad = 2.0 * std::numbers::pi / (1 << 20);   // master_pan encoder
constexpr double kModbusCountRad = 2.0 * std::numbers::pi / 131072.0;     // plain_position profile

// The daemon's side of the rig for these tests: master_pan over CANopen, slave_pan over Modbus,
// both cameras over GigE Vision.
struct Client {
  Client() {
    dc::UdpTransportOptions t;  // 127.0.0.1:11898
    dc::CanopenBusOptions bo;
    bus = std::make_unique<dc::CanopenBus>(std::make_unique<dc::UdpCanTransport>(t), bo);
    dc::CanopenAxisOptions co;
    co.name = "master_pan";
    co.node_id = 1;
    co.limits = {-3.0, 3.0, 1.0, 2.0};
    master_pan = std::make_unique<dc::CanopenAxis>(*bus, co);
    dm::LinkOptions lo;
    lo.port = 1502;
    lo.response_timeout_s = 0.1;
    dm::ModbusAxisOptions mo;
    mo.name = "slave_pan";
    mo.unit_id = 1;
    mo.limits = {-3.0, 3.0, 1.5, 3.0};
    mo.call_timeout_s = 0.2;
    slave_pan = std::make_unique<dm::ModbusAxis>(
        mo, dm::load_register_map(kSource + "/drivers/modbus/profiles/plain_position.regmap"),
        std::make_shared<dm::ModbusLink>(lo));
    for (const char* serial : {"ITEST-M", "ITEST-S"}) {
      drivers::aravis::AravisCameraOptions ao;
      ao.name = serial;
      ao.serial = serial;
      ao.frame_rate_hz = 30.0;
      ao.exposure_s = 0.004;
      ao.packet_size_bytes = 8000;
      cams.push_back(std::make_unique<drivers::aravis::AravisCamera>(ao));
    }
  }
  void start() {
    master_pan->configure();
    master_pan->activate();
    ASSERT_TRUE(master_pan->set_mode(drivers::AxisMode::kProfilePosition).is_ok());
    slave_pan->configure();
    slave_pan->activate();
    ASSERT_TRUE(slave_pan->set_mode(drivers::AxisMode::kProfilePosition).is_ok());
    for (auto& c : cams) {
      c->configure();
      c->activate();
    }
    // Both cameras are pulled on their own threads; frame hashes are collected per camera.
    for (size_t i = 0; i < cams.size(); ++i) {
      pullers.emplace_back([this, i] {
        Frame f;
        while (!stop_pulling) {
          if (!cams[i]->take_latest(&f, kTakeTimeoutNs).is_ok()) continue;
          if (f.status != drivers::FrameStatus::kComplete) continue;
          std::lock_guard lock(mutex);
          hashes[i].push_back(frame_hash(f.data.data(), f.data.size()));
        }
      });
    }
  }
  void stop() {
    stop_pulling = true;
    for (auto& t : pullers) t.join();
    pullers.clear();
    for (auto& c : cams) c->deactivate();
    master_pan->deactivate();
    slave_pan->deactivate();
  }
  std::unique_ptr<dc::CanopenBus> bus;
  std::unique_ptr<dc::CanopenAxis> master_pan;
  std::unique_ptr<dm::ModbusAxis> slave_pan;
  std::vector<std::unique_ptr<drivers::aravis::AravisCamera>> cams;
  std::vector<std::thread> pullers;
  std::atomic<bool> stop_pulling{false};
  std::mutex mutex;
  std::map<size_t, std::vector<std::uint64_t>> hashes;
};

double pos(drivers::Axis& a) {
  AxisState s;
  a.read(&s);
  return s.position_rad;
}

// Records `seconds` of the itest scenario into `dir` while a client moves both pans and streams.
void record_run(const std::string& dir, double seconds) {
  SimProcess sim({"--scenario", kSource + "/tests/sim/itest_scenario.toml", "--duration",
                  std::to_string(seconds), "--record", dir},
                 "record");
  ASSERT_TRUE(sim.wait_stderr("drive slave_tilt:", 60.0)) << sim.err();
  ASSERT_NE(sim.err().find("recording to " + dir), std::string::npos) << sim.err();
  Client c;
  c.start();
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  ASSERT_TRUE(c.master_pan->write_position(0.15).is_ok());
  ASSERT_TRUE(c.slave_pan->write_position(-0.1).is_ok());
  std::this_thread::sleep_for(std::chrono::milliseconds(1200));
  ASSERT_TRUE(c.master_pan->write_position(0.05).is_ok());
  std::this_thread::sleep_for(std::chrono::milliseconds(800));
  c.stop();
  EXPECT_EQ(sim.wait_exit(seconds + 30.0), 0) << sim.err();
  EXPECT_NE(sim.out().find("\"recorded\":{\"frames\":"), std::string::npos) << sim.out();
}

struct Recorded {
  std::map<size_t, std::set<std::uint64_t>> frame_hashes;  // per camera
  std::map<size_t, std::vector<double>> positions;          // per axis, in order
  std::map<size_t, std::vector<double>> times_s;            // their measurement times
  size_t truth_lines = 0;
  std::string stop_reason;
};

Recorded read_recording(const std::string& dir) {
  Recorded r;
  recording::RecordingReader reader(dir);
  recording::Record rec;
  while (reader.next(&rec)) {
    if (const auto* f = rec.frame()) {
      r.frame_hashes[rec.header.stream].insert(
          frame_hash(rec.pixels(), static_cast<size_t>(f->width) * f->height));
    } else if (const auto* a = rec.axis()) {
      r.positions[rec.header.stream].push_back(a->position_rad);
      r.times_s[rec.header.stream].push_back(static_cast<double>(a->measured_at_ns) * 1e-9);
    } else if (rec.header.stream == 1) {
      ++r.truth_lines;
    }
  }
  r.stop_reason = reader.stop_reason();
  return r;
}

// Seconds from the first sample above `up` to the first later one below `down` (the time between
// the two recorded master_pan moves); NaN if there is none.
double move_interval(const std::vector<double>& t, const std::vector<double>& p, double up,
                     double down) {
  size_t i = 0;
  while (i < p.size() && p[i] <= up) ++i;
  size_t j = i;
  while (j < p.size() && p[j] >= down) ++j;
  return j < p.size() ? t[j] - t[i] : NAN;
}

// Distance from x to the recorded path: the samples in order, joined by straight lines (replay
// interpolates between consecutive samples).
double nearest(const std::vector<double>& v, double x) {
  double best = 1e9;
  for (size_t i = 0; i < v.size(); ++i) {
    best = std::min(best, std::abs(v[i] - x));
    if (i + 1 < v.size() && (x - v[i]) * (x - v[i + 1]) <= 0.0) return 0.0;
  }
  return best;
}

// Replays `dir` while a client streams, reads the encoders and commands a move that must not
// happen. Returns the replay's exit status; fills `served` and `read` (per axis 0 and 2).
int replay_run(const std::string& dir, Client* c, std::map<size_t, std::vector<double>>* read,
               std::string* err, std::string* out, std::vector<double>* read_times = nullptr) {
  SimProcess sim({"--replay", dir}, "replay");
  EXPECT_TRUE(sim.wait_stderr("replaying " + dir, 30.0)) << sim.err();
  c->start();
  bool commanded = false;
  const auto t0 = std::chrono::steady_clock::now();
  while (!sim.exited() && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(30)) {
    (*read)[0].push_back(pos(*c->master_pan));
    if (read_times) {
      read_times->push_back(
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    }
    (*read)[2].push_back(pos(*c->slave_pan));
    if (!commanded && std::chrono::steady_clock::now() - t0 > std::chrono::seconds(1)) {
      // Accepted by the protocols, logged, not obeyed: the encoders keep showing the recording.
      EXPECT_TRUE(c->master_pan->write_position(1.0).is_ok());
      EXPECT_TRUE(c->slave_pan->write_position(1.0).is_ok());
      commanded = true;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  c->stop();
  const int rc = sim.wait_exit(30.0);
  *err = sim.err();
  *out = sim.out();
  return rc;
}

TEST(SimRecordReplay, ReplayServesTheRecordedFramesAndEncoders) {
  PTZ_RUN_IN_NETNS("SimRecordReplay.ReplayServesTheRecordedFramesAndEncoders");
  const std::string dir = "/tmp/ptz_record_replay_" + std::to_string(getpid());
  fs::remove_all(dir);
  record_run(dir, 6.0);
  if (HasFatalFailure()) return;
  const Recorded rec = read_recording(dir);
  ASSERT_TRUE(rec.stop_reason.empty()) << rec.stop_reason;
  ASSERT_GT(rec.frame_hashes.at(0).size(), 30u);
  ASSERT_GT(rec.frame_hashes.at(1).size(), 30u);
  ASSERT_EQ(rec.positions.size(), 4u);
  EXPECT_GT(rec.positions.at(0).size(), 4000u) << "a sample per drive per millisecond";
  EXPECT_GT(rec.truth_lines, 100u);
  const auto [mn0, mx0] = std::minmax_element(rec.positions.at(0).begin(), rec.positions.at(0).end());
  ASSERT_NEAR(*mx0, 0.15, 2e-3) << "the recorded master_pan motion";

  Client c;
  std::map<size_t, std::vector<double>> read;
  std::string err, out;
  std::vector<double> read_times;
  const int rc = replay_run(dir, &c, &read, &err, &out, &read_times);
  EXPECT_EQ(rc, 0) << err;
  EXPECT_NE(out.find("\"complete\":true"), std::string::npos) << out;
  EXPECT_NE(err.find("master_pan got"), std::string::npos) << "commands are logged\n" << err;
  EXPECT_NE(err.find("not obeyed: replaying"), std::string::npos) << err;

  // Frames: every one served is byte-identical to a recorded frame of that camera; most come back.
  for (size_t cam = 0; cam < 2; ++cam) {
    SCOPED_TRACE("camera " + std::to_string(cam));
    const auto& got = c.hashes[cam];
    ASSERT_GT(got.size(), 20u);
    std::set<std::uint64_t> distinct;
    for (auto h : got) {
      EXPECT_TRUE(rec.frame_hashes.at(cam).count(h)) << "served a frame that was not recorded";
      distinct.insert(h);
    }
    EXPECT_GT(distinct.size(), rec.frame_hashes.at(cam).size() * 7 / 10);
  }
  // Encoders: what the protocols report is on the recorded path (to one count), and it runs
  // through the recorded motion — not to the 1.0 rad that was commanded during the replay.
  for (const auto& [axis, count_rad] : {std::pair{size_t{0}, kCanopenCountRad},
                                       std::pair{size_t{2}, kModbusCountRad}}) {
    SCOPED_TRACE("axis " + std::to_string(axis));
    const auto& values = read.at(axis);
    ASSERT_GT(values.size(), 100u);
    double worst = 0.0;
    for (double v : values) worst = std::max(worst, nearest(rec.positions.at(axis), v));
    EXPECT_LT(worst, 1.01 * count_rad);
    const auto [rmn, rmx] = std::minmax_element(rec.positions.at(axis).begin(),
                                                rec.positions.at(axis).end());
    const auto [vmn, vmx] = std::minmax_element(values.begin(), values.end());
    // Reads every few ms see the recorded extremes to within the motion of one read interval.
    EXPECT_NEAR(*vmx, *rmx, 1e-3);
    EXPECT_NEAR(*vmn, *rmn, 1e-3);
    EXPECT_LT(*vmx, 0.5) << "a command moved the replayed drive";
  }
  // Recorded timing: the time between the two master_pan moves is the recorded one.
  const double recorded_interval =
      move_interval(rec.times_s.at(0), rec.positions.at(0), 0.075, 0.1);
  const double replayed_interval = move_interval(read_times, read.at(0), 0.075, 0.1);
  ASSERT_FALSE(std::isnan(recorded_interval));
  EXPECT_NEAR(replayed_interval, recorded_interval, 0.05);
  fs::remove_all(dir);
}

TEST(SimRecordReplay, TruncatedRecordingReplaysUpToTheDamage) {
  PTZ_RUN_IN_NETNS("SimRecordReplay.TruncatedRecordingReplaysUpToTheDamage");
  const std::string dir = "/tmp/ptz_record_truncated_" + std::to_string(getpid());
  fs::remove_all(dir);
  record_run(dir, 5.0);
  if (HasFatalFailure()) return;
  // Cut the third segment in the middle of a record: everything after it is unreachable.
  const std::string seg = dir + "/seg-000003.ptzrec";
  ASSERT_TRUE(fs::exists(seg));
  const auto size = fs::file_size(seg);
  fs::resize_file(seg, size / 2 + 7);
  Recorded rec = read_recording(dir);
  ASSERT_NE(rec.stop_reason.find("seg-000003.ptzrec offset"), std::string::npos) << rec.stop_reason;
  ASSERT_FALSE(rec.frame_hashes[0].empty());

  Client c;
  std::map<size_t, std::vector<double>> read;
  std::string err, out;
  const int rc = replay_run(dir, &c, &read, &err, &out);
  EXPECT_EQ(rc, 65) << err;
  EXPECT_NE(err.find("replay stopped at the damage: " + dir + "/seg-000003.ptzrec offset "),
            std::string::npos) << err;
  EXPECT_NE(err.find("(after frame "), std::string::npos) << err;
  EXPECT_NE(out.find("\"complete\":false"), std::string::npos) << out;
  // Only frames from before the damage were served.
  for (size_t cam = 0; cam < 2; ++cam) {
    for (auto h : c.hashes[cam]) {
      EXPECT_TRUE(rec.frame_hashes[cam].count(h)) << "camera " << cam << " served a lost frame";
    }
  }
  fs::remove_all(dir);
}

}  // namespace
}  // namespace ptz::sim
