// Record -> replay -> compare, through the real protocols (the daemon's regression use of
// recordings, as gpsd does with its logs):
//   1. ptztrack-sim --record R serves the default scenario while the unmodified ptztrackd tracks it
//      (and records its own side with --record D: both 1 MP cameras at 30 fps, encoders, TRACK);
//   2. ptztrack-sim --replay R serves the recorded frames and encoder samples through the same fake
//      cameras and drives to a second, fresh ptztrackd;
//   3. the two TRACK outputs agree: aligned in time by the target's azimuth, for the samples ranged
//      in both runs the median direction difference is <= 0.5 mrad and the median range difference
//      <= 1 combined sigma (a systematic fault, such as frames against the wrong encoder samples,
//      moves the medians), and the directions agree within 2 mrad and the ranges within their
//      combined 2 sigma in >= 85 % of them (two real-time runs pair some slave frames with
//      different master frames: docs/recording.md); >= half of the first run's ranged samples
//      ranged again;
//   4. the daemon's own recording D (a rig recording: no scenario, the devices come from the
//      configuration in its manifest) replayed into a third ptztrackd reproduces the TRACK output
//      recorded in D, by the same measure.
// Also: the daemon's recorder lost no frame (the throughput figure of docs/recording.md).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "core/statistics.hpp"
#include "sim/recording/reader.hpp"
#include "tests/daemon/e2e_support.hpp"

namespace {

using namespace ptz::daemon::testing;

struct Sample {
  double t_s = 0, az_rad = 0, el_rad = 0;
  bool ranged = false;
  double range_m = 0, sigma_m = 0;
};

std::vector<Sample> samples(const std::vector<json>& tracks) {
  std::vector<Sample> out;
  for (const auto& t : tracks) {
    if (t.value("class", "") != "TRACK") continue;
    Sample s;
    s.t_s = static_cast<double>(t["mono_ns"].get<std::int64_t>()) * 1e-9;
    s.az_rad = t["az_deg"].get<double>() * M_PI / 180.0;
    s.el_rad = t["el_deg"].get<double>() * M_PI / 180.0;
    s.ranged = t.contains("range_m");
    if (s.ranged) {
      s.range_m = t["range_m"].get<double>();
      s.sigma_m = t["range_sigma_m"].get<double>();
    }
    out.push_back(s);
  }
  return out;
}

// The sample of `b` nearest time `t` (b sorted by time).
const Sample* nearest(const std::vector<Sample>& b, double t, double within_s) {
  const auto it = std::lower_bound(b.begin(), b.end(), t,
                                   [](const Sample& s, double v) { return s.t_s < v; });
  const Sample* best = nullptr;
  for (auto c : {it, it == b.begin() ? it : std::prev(it)}) {
    if (c == b.end()) continue;
    if (std::abs(c->t_s - t) <= within_s && (!best || std::abs(c->t_s - t) < std::abs(best->t_s - t))) {
      best = &*c;
    }
  }
  return best;
}

// Asserts that `replayed` reproduces `first`: aligned in time by the target's azimuth (the car's
// azimuth grows monotonically), the ranged samples agree in direction and range (see the top).
void compare_tracks(const char* what, const std::vector<json>& first,
                    const std::vector<json>& replayed) {
  SCOPED_TRACE(what);
  const auto a = samples(first);
  const auto b = samples(replayed);
  ASSERT_GT(a.size(), 200u);
  ASSERT_GT(b.size(), 200u);
  // Time offset between the runs: where the replay's target reaches the first run's azimuths (the
  // car's azimuth grows monotonically), median over the first run's samples.
  std::vector<double> offsets;
  for (const auto& s : a) {
    for (size_t i = 1; i < b.size(); ++i) {
      if ((b[i - 1].az_rad - s.az_rad) * (b[i].az_rad - s.az_rad) <= 0 &&
          std::abs(b[i].t_s - b[i - 1].t_s) < 0.1 && std::abs(b[i].az_rad - b[i - 1].az_rad) > 1e-6) {
        const double f = (s.az_rad - b[i - 1].az_rad) / (b[i].az_rad - b[i - 1].az_rad);
        offsets.push_back(b[i - 1].t_s + f * (b[i].t_s - b[i - 1].t_s) - s.t_s);
        break;
      }
    }
  }
  ASSERT_GT(offsets.size(), 100u);
  std::nth_element(offsets.begin(), offsets.begin() + offsets.size() / 2, offsets.end());
  const double offset = offsets[offsets.size() / 2];

  // Compared: the ranged TRACK samples (the daemon's output of record). Unranged samples carry the
  // track's prediction, and which tentative track is selected may differ between runs.
  int compared = 0, ranged_first = 0, direction_ok = 0, range_ok = 0;
  std::vector<double> direction_rad, range_sigmas;  // differences; range ones in combined sigmas
  for (const auto& s : a) {
    if (!s.ranged) continue;
    ++ranged_first;
    const Sample* r = nearest(b, s.t_s + offset, 0.017);  // the same frame, half a period
    if (r == nullptr || !r->ranged) continue;
    ++compared;
    const double d = std::hypot((r->az_rad - s.az_rad) * std::cos(s.el_rad), r->el_rad - s.el_rad);
    const double z = std::abs(r->range_m - s.range_m) / std::hypot(r->sigma_m, s.sigma_m);
    direction_rad.push_back(d);
    range_sigmas.push_back(z);
    direction_ok += d <= 2e-3;
    range_ok += z <= 2.0;
  }
  ASSERT_GT(compared, 100);
  const double direction_median = ptz::core::median(direction_rad);
  const double range_median = ptz::core::median(range_sigmas);
  std::printf(
      "replay compare (%s): offset %.3f s, %d of %d ranged samples ranged on replay too; "
      "direction difference median %.3f mrad, within 2 mrad %.1f %%; range difference "
      "median %.2f combined sigma, within 2 sigma %.1f %%\n",
      what, offset, compared, ranged_first, 1e3 * direction_median, 100.0 * direction_ok / compared,
      range_median, 100.0 * range_ok / compared);
  EXPECT_GE(double(compared) / ranged_first, 0.5);
  EXPECT_LE(direction_median, 0.5e-3);
  EXPECT_LE(range_median, 1.0);
  EXPECT_GE(double(direction_ok) / compared, 0.85);
  EXPECT_GE(double(range_ok) / compared, 0.85);
}

// `ptztrack-sim --replay recording` serving a fresh ptztrackd for `seconds`; its TRACK lines go
// to tracks<run>.jsonl. Commands must reach the replayed drives and be logged, not obeyed.
void replay_into_a_fresh_daemon(const Rig& rig, const fs::path& recording, const char* seconds,
                                const std::string& run) {
  Child replay({kBin + "ptztrack-sim", "--replay", recording.string()}, rig.dir, "replay" + run);
  ASSERT_TRUE(replay.wait_stderr("drive slave_tilt:", 90.0)) << read_file(replay.err);
  Child daemon({kBin + "ptztrackd", "--config", rig.config.string(), "--duration", seconds,
                "--track-log", (rig.dir / ("tracks" + run + ".jsonl")).string()},
               rig.dir, "daemon" + run);
  ASSERT_EQ(daemon.wait_exit(120.0), 0) << read_file(daemon.err);
  kill(replay.pid, SIGINT);
  replay.wait_exit(30.0);
  EXPECT_NE(read_file(replay.err).find("not obeyed"), std::string::npos) << read_file(replay.err);
}

TEST(RecordReplay, ReplayingARecordingReproducesTheDaemonsTrackOutput) {
  PTZ_RUN_IN_NETNS("RecordReplay.ReplayingARecordingReproducesTheDaemonsTrackOutput");
  Rig rig;
  rig.write_config();
  const fs::path sim_rec = rig.dir / "sim-recording", daemon_rec = rig.dir / "daemon-recording";
  json first_summary;
  {
    Child sim({kBin + "ptztrack-sim", "--scenario", kSource + "/sim/scenarios/default.toml",
               "--duration", "60", "--record", sim_rec.string()},
              rig.dir, "sim1");
    ASSERT_TRUE(sim.wait_stderr("drive slave_tilt:", 90.0)) << read_file(sim.err);
    Child daemon({kBin + "ptztrackd", "--config", rig.config.string(), "--duration", "36",
                  "--track-log", (rig.dir / "tracks1.jsonl").string(), "--record",
                  daemon_rec.string()},
                 rig.dir, "daemon1");
    ASSERT_EQ(daemon.wait_exit(120.0), 0) << read_file(daemon.err);
    first_summary = json::parse(read_file(daemon.out));
    // The simulator served the whole run: still alive when the daemon is done (it used to crash
    // now and then, SIGSEGV/SIGBUS: truth poses read from the joint history without the rig's
    // mutex; tests/sim/truth_threads_test.cpp), and it ends cleanly on SIGINT.
    int status = 0;
    const bool ended = waitpid(sim.pid, &status, WNOHANG) == sim.pid;
    if (ended) sim.pid = -1;
    ASSERT_FALSE(ended) << "ptztrack-sim ended before the daemon: "
        << (WIFSIGNALED(status) ? "signal " + std::to_string(WTERMSIG(status))
                                : "exit " + std::to_string(WEXITSTATUS(status)))
        << "\n" << read_file(sim.err);
    kill(sim.pid, SIGINT);
    EXPECT_EQ(sim.wait_exit(30.0), 0) << read_file(sim.err);
  }
  // The daemon's recorder kept up with both cameras.
  std::printf("record: %s\n", first_summary.dump().c_str());
  EXPECT_EQ(first_summary["record_dropped_frames"].get<int>(), 0);
  EXPECT_GE(first_summary["recorded_frames"].get<double>(),
            0.99 * (first_summary["master_frames"].get<double>() +
                    first_summary["slave_frames"].get<double>()));
  {
    ptz::sim::recording::RecordingReader reader(daemon_rec.string());
    EXPECT_EQ(reader.manifest().value("source", ""), "ptztrackd");
    EXPECT_NE(reader.manifest().value("config_toml", "").find("[master.camera]"), std::string::npos);
  }

  replay_into_a_fresh_daemon(rig, sim_rec, "36", "2");
  if (HasFatalFailure()) return;
  fs::remove_all(sim_rec);

  compare_tracks("simulator recording", read_tracks(rig.dir / "tracks1.jsonl"),
                 read_tracks(rig.dir / "tracks2.jsonl"));

  // 4. The daemon's own recording, replayed into a third daemon: the rig's regression use (no
  // scenario: the devices come from the configuration in its manifest). The reference is the
  // TRACK output recorded in it.
  std::vector<json> recorded_tracks;
  {
    ptz::sim::recording::RecordingReader reader(daemon_rec.string());
    ptz::sim::recording::Record r;
    while (reader.next(&r)) {
      if (r.type() == ptz::sim::recording::RecordType::kText &&
          r.header.stream ==
              static_cast<std::uint16_t>(ptz::sim::recording::TextStream::kDaemonOutput)) {
        recorded_tracks.push_back(json::parse(r.text()));
      }
    }
    EXPECT_EQ(reader.stop_reason(), "");
  }
  // As long as the recording (36 s, served from the replay's start): the replaying daemon's own
  // end-of-run park publishes no TRACK, so a shorter run would leave the recording's last
  // seconds uncompared.
  replay_into_a_fresh_daemon(rig, daemon_rec, "36", "3");
  if (HasFatalFailure()) return;
  fs::remove_all(daemon_rec);
  compare_tracks("daemon recording", recorded_tracks, read_tracks(rig.dir / "tracks3.jsonl"));
}

}  // namespace
