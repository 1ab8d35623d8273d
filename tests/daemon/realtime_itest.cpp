// End to end through the real protocols: ptztrack-sim serves the default scenario (GigE Vision
// cameras, CANopen CiA 402 master drives over the UDP frame hub, Modbus TCP slave drives) in a
// private network namespace, and the unmodified ptztrackd runs against it with config/sim.toml,
// started the way systemd starts it (NOTIFY_SOCKET owned by this test, WATCHDOG_USEC set).
// The daemon's TRACK output is scored against the simulator's truth file (daemon/truth_compare).
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "daemon/truth_compare.hpp"
#include "tests/daemon/e2e_support.hpp"

namespace {

using namespace ptz::daemon::testing;

TEST(RealtimeRig, TracksAndRangesTheDefaultScenarioThroughTheRealProtocols) {
  PTZ_RUN_IN_NETNS("RealtimeRig.TracksAndRangesTheDefaultScenarioThroughTheRealProtocols");
  Rig rig;
  rig.write_config();
  Child sim({kBin + "ptztrack-sim", "--scenario", kSource + "/sim/scenarios/default.toml",
             "--duration", "60", "--truth", rig.truth.string()},
            rig.dir, "sim");
  ASSERT_TRUE(sim.wait_stderr("drive slave_tilt:", 90.0)) << read_file(sim.err);

  NotifyListener notify(rig.dir / "notify.sock");
  ASSERT_TRUE(notify.bound());
  const fs::path tracks = rig.dir / "tracks.jsonl";
  // The car enters the master image ~12.7 s into the scenario, stops at the end of its road at
  // 40 s and stays in the image; the daemon starts ~3 s in and runs to ~53 s.
  Child daemon({kBin + "ptztrackd", "--config", rig.config.string(), "--duration", "50",
                "--track-log", tracks.string()},
               rig.dir, "daemon",
               {"NOTIFY_SOCKET=" + (rig.dir / "notify.sock").string(), "WATCHDOG_USEC=2000000"});
  const auto started = Clock::now();
  ASSERT_TRUE(daemon.wait_stderr("tracking; clients on", 30.0)) << read_file(daemon.err);
  // Metrics while running: promtool's own checker, when the machine has it.
  std::this_thread::sleep_for(std::chrono::seconds(3));
  const fs::path metrics = rig.dir / "metrics.txt";
  ASSERT_EQ(std::system(("curl -s -m 5 http://127.0.0.1:9948/metrics > " + metrics.string()).c_str()), 0);
  const std::string metrics_text = read_file(metrics);
  EXPECT_NE(metrics_text.find("ptztrack_frame_to_setpoint_seconds_bucket"), std::string::npos);
  EXPECT_NE(metrics_text.find("ptztrack_drive_state{axis=\"slave_pan\"} 2"), std::string::npos)
      << metrics_text;
  if (std::system("command -v promtool >/dev/null") == 0) {
    EXPECT_EQ(std::system(("promtool check metrics < " + metrics.string()).c_str()), 0);
  }
  ASSERT_EQ(daemon.wait_exit(90.0), 0) << read_file(daemon.err);
  const double daemon_s = std::chrono::duration<double>(Clock::now() - started).count();

  // The notify protocol: READY once streaming, watchdog pings throughout, STOPPING at the end.
  const auto messages = notify.messages();
  int ready = 0, pings = 0, stopping = 0;
  std::int64_t stopping_ns = 0;  // CLOCK_MONOTONIC, as TRACK's mono_ns
  for (const auto& m : messages) {
    ready += m.text.find("READY=1") != std::string::npos;
    pings += m.text.find("WATCHDOG=1") != std::string::npos;
    if (m.text.find("STOPPING=1") != std::string::npos) {
      ++stopping;
      stopping_ns =
          std::chrono::duration_cast<std::chrono::nanoseconds>(m.at.time_since_epoch()).count();
    }
  }
  EXPECT_EQ(ready, 1);
  EXPECT_EQ(stopping, 1);
  EXPECT_GE(pings, static_cast<int>(daemon_s / 1.0) - 4) << "a ping per second (WatchdogSec/2)";

  const json summary = json::parse(read_file(daemon.out));
  std::printf("daemon summary: %s\n", summary.dump().c_str());
  EXPECT_EQ(summary["setpoints_outside_limits"].get<int>(), 0);
  EXPECT_LE(summary["drop_fraction"].get<double>(), 0.01);

  ptz::daemon::TruthIndex truth(rig.truth.string(), 1280, 800);
  const auto track_lines = read_tracks(tracks);
  // TRACK only while tracking: none from a frame exposed after STOPPING=1 (then the rig parks).
  ASSERT_GT(stopping_ns, 0);
  int after_stopping = 0;
  for (const auto& t : track_lines)
    after_stopping += t.value("mono_ns", std::int64_t{0}) > stopping_ns;
  EXPECT_EQ(after_stopping, 0) << "TRACK lines exposed while parking";
  const auto score = truth.score_run(track_lines);
  std::printf("e2e: acquire %.2f s, central quarter %.1f %% of %d, pointing p50 %.1f p95 %.1f px, "
              "range within 2 sigma %.1f %% of %d, latency p50 %.2f p99 %.2f ms\n",
              score.time_to_acquire_s(), 100 * score.central_fraction(),
              score.slave_frames_after_acquisition, score.pointing_error_p50_px,
              score.pointing_error_p95_px, 100 * score.range_fraction(), score.range_samples,
              summary["latency_p50_ms"].get<double>(), summary["latency_p99_ms"].get<double>());
  ASSERT_GE(score.acquired_s, 0.0) << "never acquired";
  EXPECT_GT(score.slave_frames_after_acquisition, 300);
  EXPECT_GE(score.central_fraction(), 0.95);
  EXPECT_GT(score.range_samples, 100);
  // The daemon's goals: acquire within 2 s and range within 2 sigma in >= 90 % of samples.
  EXPECT_LE(score.time_to_acquire_s(), 2.0);
  EXPECT_GE(score.range_fraction(), 0.9);

  // The stopped car stays tracked (docs/tracking.md, "Held regions"): without holding its region
  // out of the background's learning it was lost 4-6 s after it stopped.
  const std::int64_t scenario_zero_ns = scenario_zero_mono_ns(rig.truth);
  ASSERT_GE(scenario_zero_ns, 0) << "no frame in the truth file";
  std::vector<json> stopped;
  for (const auto& t : track_lines) {
    if (t.value("mono_ns", std::int64_t{0}) > scenario_zero_ns + 47'000'000'000)
      stopped.push_back(t);
  }
  const auto stopped_score = truth.score_run(stopped);
  std::printf("stopped car, from 7 s after it stopped: central quarter %.1f %% of %d\n",
              100 * stopped_score.central_fraction(), stopped_score.slave_frames_after_acquisition);
  EXPECT_GT(stopped_score.slave_frames_after_acquisition, 60);
  EXPECT_GE(stopped_score.central_fraction(), 0.95);
}

// Device faults through the real protocols: the default scenario with the faults of
// sim/scenarios/distractors.toml added (that scenario's scene renders too slowly here for real
// time): the slave camera stops for 3 s at 20 s, the master loses 2 % of its packets from 30 s to
// 35 s, the master tilt drive faults at 40 s. The daemon must name each, hold the slave while its camera is gone and
// track again after, quick-stop the rig on the drive fault, never command outside the limits,
// and end on time with exit status 0.
TEST(RealtimeRig, NamesCameraLossAndADriveFaultAndKeepsRunning) {
  PTZ_RUN_IN_NETNS("RealtimeRig.NamesCameraLossAndADriveFaultAndKeepsRunning");
  Rig rig;
  rig.write_config();
  const fs::path scenario = rig.default_scenario_with(
      "faults.toml",
      "[[faults]]\nat_s = 20.0\nkind = \"camera_lost\"\ndevice = \"slave\"\n"
      "duration_s = 3.0\n\n[[faults]]\nat_s = 30.0\nkind = \"packet_drop\"\n"
      "device = \"master\"\nduration_s = 5.0\nprobability = 0.02\n\n"
      "[[faults]]\nat_s = 40.0\nkind = \"drive_fault\"\ndevice = \"master_tilt\"\n"
      "code = 0x7500\n");
  Child sim({kBin + "ptztrack-sim", "--scenario", scenario.string(), "--duration", "70", "--truth",
             rig.truth.string()},
            rig.dir, "sim");
  ASSERT_TRUE(sim.wait_stderr("drive slave_tilt:", 90.0)) << read_file(sim.err);
  const fs::path tracks = rig.dir / "tracks.jsonl";
  Child daemon({kBin + "ptztrackd", "--config", rig.config.string(), "--duration", "44",
                "--track-log", tracks.string()},
               rig.dir, "daemon");
  ASSERT_EQ(daemon.wait_exit(120.0), 0) << read_file(daemon.err);
  const json summary = json::parse(read_file(daemon.out));
  std::printf("daemon summary: %s\n", summary.dump().c_str());
  const std::string faults = summary["faults"].get<std::string>();
  EXPECT_NE(faults.find("camera slave: no frames"), std::string::npos) << faults;
  EXPECT_NE(faults.find("drive master.tilt: fault"), std::string::npos) << faults;
  // Not a communication fault (EMCY 0x7500): the operator's to clear, the daemon does not.
  EXPECT_NE(faults.find("rig stopped"), std::string::npos) << faults;
  EXPECT_EQ(summary["drive_recoveries"].get<int>(), 0);
  EXPECT_EQ(summary["setpoints_outside_limits"].get<int>(), 0);

  // Scenario time of each TRACK line (the faults' clock).
  const std::int64_t zero_ns = scenario_zero_mono_ns(rig.truth);
  ASSERT_GE(zero_ns, 0) << "no frame in the truth file";
  int before_loss = 0, during_loss = 0, after_loss = 0, after_drive_fault = 0;
  for (const json& t : read_tracks(tracks)) {
    const double at_s = 1e-9 * static_cast<double>(t["mono_ns"].get<std::int64_t>() - zero_ns);
    if (at_s < 20.0) ++before_loss;
    else if (at_s > 20.6 && at_s < 22.9) ++during_loss;  // the slave camera's frames stopped
    else if (at_s > 25.0 && at_s < 40.0) ++after_loss;
    else if (at_s > 41.0) ++after_drive_fault;
  }
  std::printf("TRACK lines: %d before the camera loss, %d during, %d after, %d after the drive "
              "fault\n", before_loss, during_loss, after_loss, after_drive_fault);
  EXPECT_GT(before_loss, 50);
  EXPECT_EQ(during_loss, 0) << "no slave frames, no TRACK";
  EXPECT_GT(after_loss, 100) << "tracking resumes once the slave camera is back";
  // The slave still streams after the drive fault, but the rig is stopped: the daemon keeps
  // reporting what it sees; what matters is that it did not crash or hang (exit 0 above).
  EXPECT_NE(read_file(daemon.err).find("fault: drive master.tilt"), std::string::npos);
}

// A missed master heartbeat (a host stall longer than the drives' 50 ms consumer time, seen on
// loaded CI machines): the CANopen master drives fault with EMCY 0x8130; the daemon resets them,
// enables them again and tracks on instead of stopping the rig until an operator restarts it.
// The heartbeat on the CAN bus stops for 0.3 s, 17 s after the daemon started tracking.
TEST(RealtimeRig, RecoversFromAMissedMasterHeartbeatAndTracksOn) {
  PTZ_RUN_IN_NETNS("RealtimeRig.RecoversFromAMissedMasterHeartbeatAndTracksOn");
  Rig rig;
  rig.write_config();
  Child sim({kBin + "ptztrack-sim", "--scenario", kSource + "/sim/scenarios/default.toml",
             "--duration", "50", "--truth", rig.truth.string()},
            rig.dir, "sim");
  ASSERT_TRUE(sim.wait_stderr("drive slave_tilt:", 90.0)) << read_file(sim.err);
  const fs::path tracks = rig.dir / "tracks.jsonl";
  const auto spawned_ns =
      std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch()).count();
  Child daemon({kBin + "ptztrackd", "--config", rig.config.string(), "--duration", "30",
                "--track-log", tracks.string()},
               rig.dir, "daemon", {"PTZ_TEST_STALL=heartbeat:17:0.3"});
  ASSERT_EQ(daemon.wait_exit(90.0), 0) << read_file(daemon.err);
  const json summary = json::parse(read_file(daemon.out));
  std::printf("daemon summary: %s\n", summary.dump().c_str());
  const std::string faults = summary["faults"].get<std::string>();
  EXPECT_NE(faults.find("drive master.pan: fault (life guard or heartbeat error"),
            std::string::npos)
      << faults;
  EXPECT_NE(faults.find(", recovering"), std::string::npos) << faults;
  EXPECT_EQ(faults.find("rig stopped"), std::string::npos) << faults;
  EXPECT_EQ(summary["drive_recoveries"].get<int>(), 1);
  EXPECT_GE(summary["heartbeat_gap_max_ms"].get<double>(), 9.0)
      << "a gap of at least the 10 ms period";
  EXPECT_NE(read_file(daemon.err).find("drives recovered"), std::string::npos)
      << read_file(daemon.err);
  EXPECT_EQ(summary["setpoints_outside_limits"].get<int>(), 0);

  // Tracking after the recovery: frames exposed 3 s after the stall began (at most ~2 s of device
  // set-up between the spawn and the start of tracking, and the recovery, fit in that), scored
  // against the truth as in the test above.
  const std::int64_t after_ns = spawned_ns + static_cast<std::int64_t>(20e9);
  std::vector<json> after;
  for (const auto& t : read_tracks(tracks)) {
    if (t.value("mono_ns", std::int64_t{0}) > after_ns) after.push_back(t);
  }
  ptz::daemon::TruthIndex truth(rig.truth.string(), 1280, 800);
  const auto score = truth.score_run(after);
  std::printf(
      "after the recovery: central quarter %.1f %% of %d, pointing p50 %.1f p95 %.1f px, "
      "range within 2 sigma %.1f %% of %d\n",
      100 * score.central_fraction(), score.slave_frames_after_acquisition,
      score.pointing_error_p50_px, score.pointing_error_p95_px, 100 * score.range_fraction(),
      score.range_samples);
  EXPECT_GT(score.slave_frames_after_acquisition, 150);
  EXPECT_GE(score.central_fraction(), 0.95);
  EXPECT_GT(score.range_samples, 50);
}

// Drives the daemon lost: the master pan drive goes silent (no heartbeat, no replies) for 2 s at
// 18 s of the scenario, the slave pan drive stops answering Modbus for 3 s at 24 s, the master tilt
// drive is powered off for 1 s at 30 s and boots (pre-operational, its dictionary at defaults).
// Each time the daemon names the lost drive, holds the rig stopped (its encoder is stale), sets the
// drive up again once it answers, enables it and tracks on.
TEST(RealtimeRig, WaitsForALostDriveAndTracksOnOnceItIsBack) {
  PTZ_RUN_IN_NETNS("RealtimeRig.WaitsForALostDriveAndTracksOnOnceItIsBack");
  Rig rig;
  rig.write_config();
  const fs::path scenario = rig.default_scenario_with(
      "lost.toml",
      "[[faults]]\nat_s = 18.0\nkind = \"heartbeat_loss\"\ndevice = \"master_pan\"\n"
      "duration_s = 2.0\n\n[[faults]]\nat_s = 24.0\nkind = \"modbus_timeout\"\n"
      "device = \"slave_pan\"\nduration_s = 3.0\n\n[[faults]]\nat_s = 30.0\n"
      "kind = \"drive_reboot\"\ndevice = \"master_tilt\"\nduration_s = 1.0\n");
  Child sim({kBin + "ptztrack-sim", "--scenario", scenario.string(), "--duration", "60", "--truth",
             rig.truth.string()},
            rig.dir, "sim");
  ASSERT_TRUE(sim.wait_stderr("drive slave_tilt:", 90.0)) << read_file(sim.err);
  const fs::path tracks = rig.dir / "tracks.jsonl";
  Child daemon({kBin + "ptztrackd", "--config", rig.config.string(), "--duration", "42",
                "--track-log", tracks.string()},
               rig.dir, "daemon");
  ASSERT_EQ(daemon.wait_exit(90.0), 0) << read_file(daemon.err);
  const json summary = json::parse(read_file(daemon.out));
  std::printf("daemon summary: %s\n", summary.dump().c_str());
  const std::string faults = summary["faults"].get<std::string>();
  EXPECT_NE(faults.find("drive master.pan: lost (canopen axis 'master.pan' node 1: drive lost (no "
                        "heartbeat for"),
            std::string::npos)
      << faults;
  EXPECT_NE(faults.find("drive slave.pan: lost (modbus axis 'slave.pan':"), std::string::npos)
      << faults;
  EXPECT_NE(faults.find("drive master.tilt: lost (canopen axis 'master.tilt' node 2:"),
            std::string::npos)
      << faults;
  EXPECT_EQ(faults.find("rig stopped"), std::string::npos) << faults;
  EXPECT_EQ(summary["drive_recoveries"].get<int>(), 3);
  EXPECT_EQ(summary["setpoints_outside_limits"].get<int>(), 0);

  // The scenario's clock in CLOCK_MONOTONIC, for the faults' times.
  const std::int64_t scenario_zero_ns = scenario_zero_mono_ns(rig.truth);
  ASSERT_GE(scenario_zero_ns, 0) << "no frame in the truth file";
  const auto at = [&](double t_s) {
    return scenario_zero_ns + static_cast<std::int64_t>(t_s * 1e9);
  };
  // No TRACK from a slave frame exposed while a drive was lost (after the driver's 100 ms /
  // Modbus's 20 missed replies, and before its recovery).
  const std::vector<json> track_lines = read_tracks(tracks);
  int while_lost = 0;
  for (const auto& t : track_lines) {
    const std::int64_t mono = t.value("mono_ns", std::int64_t{0});
    while_lost += (mono > at(18.5) && mono < at(20.0)) || (mono > at(25.5) && mono < at(27.0)) ||
                  (mono > at(30.5) && mono < at(31.0));
  }
  EXPECT_EQ(while_lost, 0) << "TRACK lines while a drive was lost";
  // Tracking after the last recovery, from 3 s after the drive booted (the car stops at 40 s and
  // stays in the master image).
  std::vector<json> after;
  for (const auto& t : track_lines) {
    if (t.value("mono_ns", std::int64_t{0}) > at(34.0)) after.push_back(t);
  }
  ptz::daemon::TruthIndex truth(rig.truth.string(), 1280, 800);
  const auto score = truth.score_run(after);
  std::printf(
      "after the recoveries: central quarter %.1f %% of %d, range within 2 sigma %.1f %% "
      "of %d\n",
      100 * score.central_fraction(), score.slave_frames_after_acquisition,
      100 * score.range_fraction(), score.range_samples);
  EXPECT_GT(score.slave_frames_after_acquisition, 100);
  EXPECT_GE(score.central_fraction(), 0.95);
}

// A host that keeps stalling: with service.max_drive_recoveries_per_hour = 1, the first missed
// heartbeat (6 s in) is recovered, the second (12 s in) leaves the rig stopped for the operator.
TEST(RealtimeRig, SpentRecoveriesLeaveTheRigStopped) {
  PTZ_RUN_IN_NETNS("RealtimeRig.SpentRecoveriesLeaveTheRigStopped");
  Rig rig;
  rig.write_config();
  std::string text = read_file(rig.config);
  replace(&text, "park_timeout_s = 10", "park_timeout_s = 10\nmax_drive_recoveries_per_hour = 1");
  std::ofstream(rig.config) << text;
  Child sim({kBin + "ptztrack-sim", "--scenario", kSource + "/sim/scenarios/default.toml",
             "--duration", "30"},
            rig.dir, "sim");
  ASSERT_TRUE(sim.wait_stderr("drive slave_tilt:", 90.0)) << read_file(sim.err);
  Child daemon({kBin + "ptztrackd", "--config", rig.config.string(), "--duration", "16"}, rig.dir,
               "daemon", {"PTZ_TEST_STALL=heartbeat:6:0.3,heartbeat:12:0.3"});
  ASSERT_EQ(daemon.wait_exit(60.0), 0) << read_file(daemon.err);
  const json summary = json::parse(read_file(daemon.out));
  std::printf("daemon summary: %s\n", summary.dump().c_str());
  const std::string faults = summary["faults"].get<std::string>();
  EXPECT_EQ(summary["drive_recoveries"].get<int>(), 1);
  EXPECT_NE(faults.find("drive master.pan: fault (life guard or heartbeat error (master heartbeat "
                        "lost)), recovering"),
            std::string::npos)
      << faults;
  EXPECT_NE(faults.find("drive master.pan: fault (life guard or heartbeat error (master heartbeat "
                        "lost)), rig stopped"),
            std::string::npos)
      << faults;
  const std::string err = read_file(daemon.err);
  EXPECT_NE(err.find("drives recovered"), std::string::npos) << err;
  EXPECT_LT(err.find("drives recovered"), err.find("rig stopped")) << err;
}

// RECORD through the client protocol (ptztrack-ctl): a named recording starts and stops while the
// daemon runs; paths out of the recordings folder, a second start and a stop with nothing live are
// refused with a reason; every frame the recorder got is written.
TEST(RealtimeRig, RecordRequestsStartAndStopARecording) {
  PTZ_RUN_IN_NETNS("RealtimeRig.RecordRequestsStartAndStopARecording");
  Rig rig;
  rig.write_config();
  const fs::path token = rig.dir / "token";
  std::ofstream(token) << "record-test-token-0123456789\n";
  fs::permissions(token, fs::perms::owner_read | fs::perms::owner_write);
  std::string text = read_file(rig.config);
  replace(&text, "token_file = \"\"", "token_file = \"" + token.string() + "\"");
  std::ofstream(rig.config) << text;

  Child sim({kBin + "ptztrack-sim", "--scenario", kSource + "/sim/scenarios/default.toml",
             "--duration", "40"},
            rig.dir, "sim");
  ASSERT_TRUE(sim.wait_stderr("drive slave_tilt:", 90.0)) << read_file(sim.err);
  const fs::path root = rig.dir / "recordings";
  Child daemon({kBin + "ptztrackd", "--config", rig.config.string(), "--duration", "12",
                "--record-root", root.string()},
               rig.dir, "daemon");
  ASSERT_TRUE(daemon.wait_stderr("tracking; clients on", 30.0)) << read_file(daemon.err);
  auto ctl = [&](const std::string& words) {
    const fs::path out = rig.dir / "ctl.out";
    const int rc = std::system((kBin + "ptztrack-ctl --token-file " + token.string() + " " + words +
                                " > " + out.string() + " 2>&1").c_str());
    return std::make_pair(WIFEXITED(rc) ? WEXITSTATUS(rc) : -1, read_file(out));
  };
  auto [rc_bad, bad] = ctl("record ../outside");
  EXPECT_NE(rc_bad, 0) << bad;
  EXPECT_NE(bad.find("'name' must be"), std::string::npos) << bad;
  auto [rc_idle_stop, idle_stop] = ctl("record --stop");
  EXPECT_NE(rc_idle_stop, 0);
  EXPECT_NE(idle_stop.find("not recording"), std::string::npos) << idle_stop;
  auto [rc_start, start] = ctl("record run1");
  ASSERT_EQ(rc_start, 0) << start;
  auto [rc_again, again] = ctl("record run2");
  EXPECT_NE(rc_again, 0);
  EXPECT_NE(again.find("already recording"), std::string::npos) << again;
  std::this_thread::sleep_for(std::chrono::seconds(3));
  auto [rc_status, status] = ctl("status");
  EXPECT_EQ(rc_status, 0);
  EXPECT_NE(status.find("run1"), std::string::npos) << "HEALTH names the live recording: " << status;
  auto [rc_stop, stop] = ctl("record --stop");
  EXPECT_EQ(rc_stop, 0) << stop;
  // The same name again: the folder exists, so the recorder refuses it (nothing is overwritten).
  auto [rc_reuse, reuse] = ctl("record run1");
  EXPECT_NE(rc_reuse, 0) << reuse;
  ASSERT_EQ(daemon.wait_exit(60.0), 0) << read_file(daemon.err);

  EXPECT_TRUE(fs::exists(root / "run1" / "manifest.json"));
  EXPECT_FALSE(fs::exists(root / "run2"));
  EXPECT_FALSE(fs::exists(rig.dir / "outside"));
  const json summary = json::parse(read_file(daemon.out));
  // ~3 s of both cameras at 30 fps.
  EXPECT_GT(summary["recorded_frames"].get<int>(), 100) << summary.dump();
  EXPECT_EQ(summary["record_dropped_frames"].get<int>(), 0) << summary.dump();
}

TEST(RealtimeRig, WatchdogPingsStopWhileALoopStalls) {
  PTZ_RUN_IN_NETNS("RealtimeRig.WatchdogPingsStopWhileALoopStalls");
  Rig rig;
  rig.write_config();
  Child sim({kBin + "ptztrack-sim", "--scenario", kSource + "/sim/scenarios/default.toml",
             "--duration", "40"},
            rig.dir, "sim");
  ASSERT_TRUE(sim.wait_stderr("drive slave_tilt:", 90.0)) << read_file(sim.err);
  NotifyListener notify(rig.dir / "notify.sock");
  // The control loop stalls for 3 s, 4 s after start; the daemon is asked to stop at 10 s.
  Child daemon({kBin + "ptztrackd", "--config", rig.config.string(), "--duration", "10"}, rig.dir,
               "daemon",
               {"NOTIFY_SOCKET=" + (rig.dir / "notify.sock").string(), "WATCHDOG_USEC=1000000",
                "PTZ_TEST_STALL=control:4:3"});
  ASSERT_EQ(daemon.wait_exit(60.0), 0) << read_file(daemon.err);
  const auto messages = notify.messages();
  Clock::time_point ready_at{};
  std::vector<double> pings;
  for (const auto& m : messages) {
    if (m.text.find("READY=1") != std::string::npos) ready_at = m.at;
  }
  ASSERT_NE(ready_at, Clock::time_point{}) << "no READY=1";
  for (const auto& m : messages) {
    if (m.text.find("WATCHDOG=1") != std::string::npos) {
      pings.push_back(std::chrono::duration<double>(m.at - ready_at).count());
    }
  }
  ASSERT_GT(pings.size(), 6u);
  // Largest gap between pings: the stall (3 s, less the loop's 0.5 s allowance), against 0.5 s
  // pings otherwise.
  double largest = 0, largest_at = 0;
  for (size_t i = 1; i < pings.size(); ++i) {
    if (pings[i] - pings[i - 1] > largest) {
      largest = pings[i] - pings[i - 1];
      largest_at = pings[i - 1];
    }
  }
  EXPECT_GT(largest, 2.0) << "pings continued while the control loop stalled";
  EXPECT_NEAR(largest_at, 4.5, 1.0);
  EXPECT_NE(read_file(daemon.err).find("loop control stalled"), std::string::npos)
      << read_file(daemon.err);
  // And pings resumed after the stall.
  EXPECT_GT(pings.back(), largest_at + largest + 1.0);
}

}  // namespace
