// The slave's motorised zoom end to end through the real protocols: ptztrack-sim serves
// sim/scenarios/zoom.toml (the default scenario plus a Modbus lens motor, unit 3 on the slave's
// link) in a private network namespace, ptztrackd runs config/sim-zoom.toml (its zoom policy on the
// selected track, the zoom lens model from ptztrack-sim-calibration). Scored against the truth
// file: the zoom moves and keeps the car's image size steadier than its angular size, the daemon
// sees each slave frame through the focal length of the zoom the lens really was at, and the
// slave stays centred.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>

#include "daemon/truth_compare.hpp"
#include "sim/recording/reader.hpp"
#include "sim/scenario.hpp"
#include "tests/daemon/e2e_support.hpp"

namespace {

using namespace ptz::daemon::testing;

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  return v[static_cast<size_t>(q * static_cast<double>(v.size() - 1))];
}

const std::string kZoomScenario = kSource + "/sim/scenarios/zoom.toml";

// The simulator's true rig (and zoom lens) as calibration files, config/sim-zoom.toml pointing at them.
void write_zoom_config(Rig* rig) {
  ASSERT_EQ(std::system((kBin + "ptztrack-sim-calibration --scenario " + kZoomScenario + " --out " +
                         (rig->dir / "cal").string() + " >/dev/null")
                            .c_str()),
            0);
  ASSERT_TRUE(fs::exists(rig->dir / "cal" / "slave_zoom_lens.json"));
  std::string text = read_file(fs::path(kSource) / "config" / "sim-zoom.toml");
  replace(&text, "file = \"../build/sim/calibration.json\"",
          "file = \"" + (rig->dir / "cal" / "calibration.json").string() + "\"");
  replace(&text, "slave_intrinsics = \"../build/sim/slave_intrinsics.yaml\"",
          "slave_intrinsics = \"" + (rig->dir / "cal" / "slave_intrinsics.yaml").string() + "\"");
  replace(&text, "slave_zoom_lens = \"../build/sim/slave_zoom_lens.json\"",
          "slave_zoom_lens = \"" + (rig->dir / "cal" / "slave_zoom_lens.json").string() + "\"");
  rig->config = rig->dir / "ptztrackd.toml";
  std::ofstream(rig->config) << text;
}

TEST(RealtimeRig, ZoomFollowsThePolicyAndKeepsTheSlaveCentred) {
  PTZ_RUN_IN_NETNS("RealtimeRig.ZoomFollowsThePolicyAndKeepsTheSlaveCentred");
  Rig rig;
  const std::string& scenario_path = kZoomScenario;
  write_zoom_config(&rig);
  if (HasFatalFailure()) return;

  Child sim({kBin + "ptztrack-sim", "--scenario", scenario_path, "--duration", "60", "--truth",
             rig.truth.string()},
            rig.dir, "sim");
  ASSERT_TRUE(sim.wait_stderr("drive slave_zoom:", 90.0)) << read_file(sim.err);
  const fs::path tracks = rig.dir / "tracks.jsonl";
  // The car enters the master image ~12.7 s in; it is followed from ~200 m to ~400 m range.
  Child daemon({kBin + "ptztrackd", "--config", rig.config.string(), "--duration", "38",
                "--track-log", tracks.string()},
               rig.dir, "daemon");
  // The zoom axis in the metrics while running (enabled, its position in counts).
  ASSERT_TRUE(daemon.wait_stderr("tracking; clients on", 30.0)) << read_file(daemon.err);
  std::this_thread::sleep_for(std::chrono::seconds(3));
  const fs::path metrics = rig.dir / "metrics.txt";
  ASSERT_EQ(std::system(("curl -s -m 5 http://127.0.0.1:9948/metrics > " + metrics.string()).c_str()), 0);
  const std::string metrics_text = read_file(metrics);
  EXPECT_NE(metrics_text.find("ptztrack_drive_state{axis=\"slave_zoom\"} 2"), std::string::npos)
      << metrics_text;
  EXPECT_NE(metrics_text.find("ptztrack_slave_zoom_counts "), std::string::npos) << metrics_text;
  ASSERT_EQ(daemon.wait_exit(120.0), 0) << read_file(daemon.err);
  const json summary = json::parse(read_file(daemon.out));
  std::printf("daemon summary: %s\n", summary.dump().c_str());
  EXPECT_EQ(summary["setpoints_outside_limits"].get<int>(), 0);

  // Still centred, scored as the default scenario's e2e test scores it.
  ptz::daemon::TruthIndex index(rig.truth.string(), 1280, 800);
  const std::vector<json> track_lines = read_tracks(tracks);
  const auto score = index.score_run(track_lines);
  std::printf("zoom e2e: acquire %.2f s, central quarter %.1f %% of %d, pointing p50 %.1f p95 %.1f "
              "px, range within 2 sigma %.1f %% of %d\n",
              score.time_to_acquire_s(), 100 * score.central_fraction(),
              score.slave_frames_after_acquisition, score.pointing_error_p50_px,
              score.pointing_error_p95_px, 100 * score.range_fraction(), score.range_samples);
  ASSERT_GE(score.acquired_s, 0.0) << "never acquired";
  EXPECT_GT(score.slave_frames_after_acquisition, 300);
  EXPECT_GE(score.central_fraction(), 0.9);

  // The truth: per slave frame the lens's zoom and the car's box in the image.
  const ptz::sim::Scenario scenario = ptz::sim::load_scenario(scenario_path);
  const ptz::sim::LensSpec& lens = scenario.camera("slave")->lens;
  struct SlaveTruth {
    double zoom = 0.0, focal_px = 0.0, extent_px = 0.0;
    bool car_in_image = false;
  };
  std::map<std::int64_t, SlaveTruth> truth;  // by exposure_mid_ns
  {
    std::ifstream in(rig.truth);
    std::string line;
    while (std::getline(in, line)) {
      const json j = json::parse(line, nullptr, false);
      if (!j.is_object() || j.value("type", "") != "frame" || j.value("camera", "") != "slave") continue;
      ASSERT_TRUE(j.contains("slave_zoom")) << "truth frames carry the slave zoom";
      SlaveTruth t;
      t.zoom = j["slave_zoom"].get<double>();
      t.focal_px = lens.at(t.zoom).focal_length_px;
      for (const json& target : j["targets"]) {
        if (target["name"] != "car" || !target.value("in_image", false) || !target.contains("box_px")) continue;
        const auto b = target["box_px"];
        t.extent_px = std::max(b[2].get<double>() - b[0].get<double>(),
                               b[3].get<double>() - b[1].get<double>());
        t.car_in_image = true;
      }
      truth[j["exposure_mid_ns"].get<std::int64_t>()] = t;
    }
  }
  ASSERT_GT(truth.size(), 300u);

  // Over the followed part (TRACK lines' slave frames): the zoom moved, the car's image extent
  // (fraction of the width) stays near the policy's 6 % and varies less than its angular size.
  std::vector<double> zooms, fractions, angular, focal_error;
  for (const json& t : track_lines) {
    // The slave frame of this TRACK line (exposure times agree to well under a frame period).
    constexpr std::int64_t kMatchNs = 2'000'000;
    const std::int64_t mono_ns = t["mono_ns"].get<std::int64_t>();
    const auto it = truth.lower_bound(mono_ns - kMatchNs);
    if (it == truth.end() || it->first > mono_ns + kMatchNs) continue;
    zooms.push_back(it->second.zoom);
    if (it->second.car_in_image) {
      fractions.push_back(it->second.extent_px / 1280.0);
      angular.push_back(it->second.extent_px / it->second.focal_px);
    }
    // The intrinsics the daemon used for this frame: at the zoom the lens was at.
    if (t.contains("slave_focal_px")) {
      focal_error.push_back(std::abs(t["slave_focal_px"].get<double>() - it->second.focal_px) /
                            it->second.focal_px);
    }
  }
  ASSERT_GT(fractions.size(), 200u);
  ASSERT_GT(focal_error.size(), 200u) << "TRACK lines carry slave_focal_px with the zoom loop";
  const double zoom_lo = quantile(zooms, 0.02), zoom_hi = quantile(zooms, 0.98);
  const double fraction_p50 = quantile(fractions, 0.5);
  const double fraction_spread = quantile(fractions, 0.9) / quantile(fractions, 0.1);
  const double angular_spread = quantile(angular, 0.9) / quantile(angular, 0.1);
  std::printf("zoom e2e: zoom %.3f..%.3f (start 0.5), car extent p50 %.3f of the width (policy "
              "0.06), spread p90/p10 %.2f in the image against %.2f in angle, focal error p50 "
              "%.4f p99 %.4f\n",
              zoom_lo, zoom_hi, fraction_p50, fraction_spread, angular_spread,
              quantile(focal_error, 0.5), quantile(focal_error, 0.99));
  EXPECT_GT(zoom_hi - zoom_lo, 0.15) << "the zoom followed the target's size";
  EXPECT_GT(fraction_p50, 0.03);
  EXPECT_LT(fraction_p50, 0.12);
  EXPECT_LT(fraction_spread, angular_spread) << "the zoom compensates the range";
  EXPECT_LT(quantile(focal_error, 0.5), 0.01);
  EXPECT_LT(quantile(focal_error, 0.95), 0.03);
}

// A zoom drive that stops answering (Modbus, 3 s from 22 s in): HEALTH says it is lost and not
// commanded, the pan/tilt rig tracks on, the daemon sets it up again once it answers and commands
// the zoom from there.
TEST(RealtimeRig, ALostZoomDriveIsSetUpAgainWhileTheRigTracksOn) {
  PTZ_RUN_IN_NETNS("RealtimeRig.ALostZoomDriveIsSetUpAgainWhileTheRigTracksOn");
  Rig rig;
  write_zoom_config(&rig);
  if (HasFatalFailure()) return;
  const fs::path scenario = rig.scenario_with(
      "zoom_lost.toml", kZoomScenario,
      "[[faults]]\nat_s = 22.0\nkind = \"modbus_timeout\"\ndevice = \"slave_zoom\"\n"
      "duration_s = 3.0\n");
  Child sim({kBin + "ptztrack-sim", "--scenario", scenario.string(), "--duration", "60", "--truth",
             rig.truth.string()},
            rig.dir, "sim");
  ASSERT_TRUE(sim.wait_stderr("drive slave_zoom:", 90.0)) << read_file(sim.err);
  const fs::path tracks = rig.dir / "tracks.jsonl";
  Child daemon({kBin + "ptztrackd", "--config", rig.config.string(), "--duration", "38",
                "--track-log", tracks.string()},
               rig.dir, "daemon");
  ASSERT_EQ(daemon.wait_exit(120.0), 0) << read_file(daemon.err);
  const json summary = json::parse(read_file(daemon.out));
  std::printf("daemon summary: %s\n", summary.dump().c_str());
  const std::string faults = summary["faults"].get<std::string>();
  EXPECT_NE(faults.find("drive slave.zoom: lost (modbus axis 'slave.zoom':"), std::string::npos)
      << faults;
  EXPECT_NE(faults.find("zoom not commanded"), std::string::npos) << faults;
  EXPECT_EQ(faults.find("drive slave.pan"), std::string::npos) << "the zoom's link alone failed";
  EXPECT_EQ(summary["zoom_recoveries"].get<int>(), 1);
  EXPECT_EQ(summary["drive_recoveries"].get<int>(), 0) << "the pan/tilt rig was not stopped";
  const std::string err = read_file(daemon.err);
  EXPECT_NE(err.find("zoom drive recovered in"), std::string::npos) << err;

  // The scenario's clock in CLOCK_MONOTONIC, for the fault's window.
  const std::int64_t scenario_zero_ns = scenario_zero_mono_ns(rig.truth);
  std::map<std::int64_t, double> truth_zoom;  // slave frames: exposure_mid_ns -> lens zoom
  for (const json& line : read_tracks(rig.truth)) {
    if (line.value("type", "") == "frame" && line.value("camera", "") == "slave") {
      truth_zoom[line["exposure_mid_ns"].get<std::int64_t>()] = line["slave_zoom"].get<double>();
    }
  }
  ASSERT_GE(scenario_zero_ns, 0) << "no frame in the truth file";
  const auto at = [&](double t_s) {
    return scenario_zero_ns + static_cast<std::int64_t>(t_s * 1e9);
  };
  // Tracking through the fault and after it.
  std::vector<json> during, after;
  for (const json& t : read_tracks(tracks)) {
    const std::int64_t mono = t.value("mono_ns", std::int64_t{0});
    if (mono > at(23.5) && mono < at(25.0)) during.push_back(t);
    if (mono > at(26.0)) after.push_back(t);
  }
  EXPECT_GT(during.size(), 20u) << "the rig tracked on while the zoom was lost";
  ptz::daemon::TruthIndex index(rig.truth.string(), 1280, 800);
  const auto score = index.score_run(after);
  std::printf("after the zoom's recovery: central quarter %.1f %% of %d\n",
              100 * score.central_fraction(), score.slave_frames_after_acquisition);
  EXPECT_GT(score.slave_frames_after_acquisition, 100);
  EXPECT_GE(score.central_fraction(), 0.9);
  // Commanded again after the recovery: the lens moved between 26 s and the end of the run.
  const auto zoom_at = [&](double t_s) {
    const auto it = truth_zoom.lower_bound(at(t_s));
    return it == truth_zoom.end() ? std::nan("") : it->second;
  };
  std::vector<double> zooms_after;
  for (auto it = truth_zoom.lower_bound(at(26.0)); it != truth_zoom.lower_bound(at(40.0)); ++it) {
    zooms_after.push_back(it->second);
  }
  ASSERT_GT(zooms_after.size(), 100u);
  const auto [lo, hi] = std::minmax_element(zooms_after.begin(), zooms_after.end());
  std::printf("lens zoom at 22 s %.3f, 25 s %.3f, 26..40 s %.3f..%.3f\n", zoom_at(22.0),
              zoom_at(25.0), *lo, *hi);
  EXPECT_GT(*hi - *lo, 0.02) << "the zoom was commanded again after its recovery";
}

// The lens positions in a daemon recording and its replay: ptztrackd --record D with the zoom loop
// records the zoom axis (stream 4, counts) and the lens model in the manifest; ptztrack-sim
// --replay D serves the recorded counts on the replayed Modbus lens motor, so that a second
// ptztrackd with the same configuration sees the recorded frames through the recorded zoom.
TEST(RealtimeRig, ZoomIsRecordedAndReplayed) {
  PTZ_RUN_IN_NETNS("RealtimeRig.ZoomIsRecordedAndReplayed");
  Rig rig;
  write_zoom_config(&rig);
  if (HasFatalFailure()) return;
  const fs::path recording = rig.dir / "daemon-rec";
  {
    Child sim({kBin + "ptztrack-sim", "--scenario", kZoomScenario, "--duration", "40"}, rig.dir,
              "sim");
    ASSERT_TRUE(sim.wait_stderr("drive slave_zoom:", 90.0)) << read_file(sim.err);
    // The car is in view from ~12.7 s: 24 s covers acquisition and ~9 s of zoomed tracking.
    Child daemon({kBin + "ptztrackd", "--config", rig.config.string(), "--duration", "24",
                  "--record", recording.string(), "--track-log", (rig.dir / "tracks1.jsonl").string()},
                 rig.dir, "daemon1");
    ASSERT_EQ(daemon.wait_exit(120.0), 0) << read_file(daemon.err);
  }
  // The manifest names the zoom axis and carries the lens model; stream 4 holds its samples.
  std::vector<double> recorded_zoom;
  {
    ptz::sim::recording::RecordingReader reader(recording.string());
    const json& m = reader.manifest();
    ASSERT_EQ(m["axes"].size(), 5u) << m["axes"].dump();
    EXPECT_EQ(m["axes"][4], "slave_zoom");
    EXPECT_EQ(m["axis_units"][4], "counts");
    EXPECT_NE(m.value("slave_zoom_lens", "").find("ptztrack-zoom-lens"), std::string::npos);
    ptz::sim::recording::Record r;
    while (reader.next(&r)) {
      if (r.type() == ptz::sim::recording::RecordType::kAxisSample && r.header.stream == 4) {
        recorded_zoom.push_back(r.axis()->position_rad);
      }
    }
  }
  ASSERT_GT(recorded_zoom.size(), 500u) << "zoom samples at ~50 Hz for 24 s";
  const double rec_lo = quantile(recorded_zoom, 0.0), rec_hi = quantile(recorded_zoom, 1.0);
  EXPECT_GT(rec_hi - rec_lo, 500.0) << "the zoom moved while recording (counts)";

  // Replayed into a fresh daemon: it reads the recorded lens positions over Modbus.
  Child replay({kBin + "ptztrack-sim", "--replay", recording.string()}, rig.dir, "replay");
  ASSERT_TRUE(replay.wait_stderr("drive slave_zoom:", 90.0)) << read_file(replay.err);
  Child daemon({kBin + "ptztrackd", "--config", rig.config.string(), "--duration", "20",
                "--track-log", (rig.dir / "tracks2.jsonl").string()},
               rig.dir, "daemon2");
  ASSERT_EQ(daemon.wait_exit(120.0), 0) << read_file(daemon.err);
  kill(replay.pid, SIGINT);
  replay.wait_exit(30.0);
  std::vector<double> replayed_zoom;
  for (const json& t : read_tracks(rig.dir / "tracks2.jsonl")) {
    if (t.contains("slave_zoom")) replayed_zoom.push_back(t["slave_zoom"].get<double>());
  }
  std::printf("zoom replay: recorded %zu zoom samples %.0f..%.0f counts; replayed TRACK lines %zu "
              "seen at %.0f..%.0f counts\n",
              recorded_zoom.size(), rec_lo, rec_hi, replayed_zoom.size(),
              quantile(replayed_zoom, 0.0), quantile(replayed_zoom, 1.0));
  ASSERT_GT(replayed_zoom.size(), 100u);
  // Every zoom the replaying daemon saw is one the recording holds (within the encoder's
  // interpolation between two samples), and it saw most of the recorded travel.
  for (double z : replayed_zoom) {
    ASSERT_GE(z, rec_lo - 1.0);
    ASSERT_LE(z, rec_hi + 1.0);
  }
  EXPECT_GT(quantile(replayed_zoom, 1.0) - quantile(replayed_zoom, 0.0), 0.5 * (rec_hi - rec_lo));
  // The replaying daemon's zoom commands reached the replayed lens motor (logged, not obeyed).
  EXPECT_NE(read_file(replay.err).find("slave_zoom got"), std::string::npos) << read_file(replay.err);
}

}  // namespace
