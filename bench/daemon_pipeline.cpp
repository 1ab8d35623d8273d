// ptztrack-bench pipeline: the whole tracking loop on the default scenario, both 1280x800 cameras at
// 30 fps, in two modes measured in the same run:
//   realtime  ptztrack-sim + the unmodified ptztrackd (config/sim.toml) in a private network
//             namespace, through GigE Vision, CANopen and Modbus; scored against the truth file.
//   virtual   the same pipeline in-process on the simulator's virtual clock (run_virtual_pipeline):
//             the loop's accuracy without threads, protocols or a shared CPU — the baseline the
//             real-time figures are compared with (ratios in "realtime_vs_virtual").
// Also the pixel rate against the published system's (810x610 at 30 fps).
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "bench/bench.hpp"
#include "bench/daemon_rig.hpp"
#include "daemon/truth_compare.hpp"
#include "daemon/virtual_run.hpp"

namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

using ptz::bench::bin_dir;
using ptz::bench::slurp;

json realtime_run(double seconds, const fs::path& dir) {
  const std::string src = PTZ_SOURCE_DIR, bin = bin_dir();
  if (const std::string e = ptz::bench::write_sim_rig_config(dir); !e.empty()) {
    return {{"mode", "realtime"}, {"error", e}};
  }
  const std::string d = dir.string();
  const std::string script =
      "set -e; '" + bin + "/ptztrack-sim' --scenario '" + src + "/sim/scenarios/default.toml' --duration " +
      std::to_string(static_cast<int>(seconds + 60)) + " --truth '" + d + "/truth.jsonl' > '" + d +
      "/sim.out' 2> '" + d + "/sim.err' & sim=$!; "
      "for i in $(seq 1 240); do grep -q 'drive slave_tilt:' '" + d + "/sim.err' && break; sleep 0.5; done; "
      "'" + bin + "/ptztrackd' --config '" + d + "/ptztrackd.toml' --duration " +
      std::to_string(seconds) + " --track-log '" + d + "/tracks.jsonl' > '" + d + "/daemon.out' 2> '" + d +
      "/daemon.err' || rc=$?; kill -INT $sim 2>/dev/null || true; wait $sim || true; exit ${rc:-0}";
  std::ofstream(dir / "run.sh") << script << "\n";
  const std::string cmd = src + "/tools/netns.sh bash '" + (dir / "run.sh").string() + "'";
  if (std::system(cmd.c_str()) != 0) {
    return {{"mode", "realtime"}, {"error", "ptztrackd failed: " + slurp(dir / "daemon.err")}};
  }
  json summary = json::parse(slurp(dir / "daemon.out"));
  std::vector<json> tracks;
  std::ifstream in(dir / "tracks.jsonl");
  for (std::string line; std::getline(in, line);) {
    try {
      tracks.push_back(json::parse(line));
    } catch (const json::exception&) {
    }
  }
  ptz::daemon::TruthIndex truth((dir / "truth.jsonl").string(), 1280, 800);
  const ptz::daemon::TruthScore s = truth.score_run(tracks);
  return {{"mode", "realtime"},
          {"seconds", summary["seconds"]},
          {"latency_p50_ms", summary["latency_p50_ms"]},
          {"latency_p99_ms", summary["latency_p99_ms"]},
          {"fps_master", summary["fps_master"]},
          {"fps_slave", summary["fps_slave"]},
          {"drop_fraction", summary["drop_fraction"]},
          {"pointing_err_slave_px_p50", s.pointing_error_p50_px},
          {"pointing_err_slave_px_p95", s.pointing_error_p95_px},
          {"in_central_quarter_fraction", s.central_fraction()},
          {"range_within_2sigma_fraction", s.range_fraction()},
          {"range_samples", s.range_samples},
          {"cpu_ms_per_frame", summary["cpu_ms_per_frame"]},
          {"time_to_acquire_s", s.time_to_acquire_s()},
          {"control_overruns", summary["control_overruns"]},
          {"control_cycles", summary["control_cycles"]},
          {"setpoints_outside_limits", summary["setpoints_outside_limits"]}};
}

json virtual_run(double seconds) {
  ptz::daemon::VirtualRunOptions o;
  o.scenario_path = std::string(PTZ_SOURCE_DIR) + "/sim/scenarios/default.toml";
  o.duration_s = seconds;
  const ptz::daemon::VirtualRunSummary s = ptz::daemon::run_virtual_pipeline(o);
  const double frames = static_cast<double>(s.master_frames + s.slave_frames);
  return {{"mode", "virtual"},
          {"seconds", o.duration_s},
          {"fps_master", s.master_frames / s.wall_s},
          {"fps_slave", s.slave_frames / s.wall_s},
          {"drop_fraction", 0.0},
          {"pointing_err_slave_px_p50", s.pointing_error_p50_px},
          {"pointing_err_slave_px_p95", s.pointing_error_p95_px},
          {"in_central_quarter_fraction",
           s.slave_frames_after_acquisition > 0
               ? double(s.in_central_quarter) / s.slave_frames_after_acquisition
               : 0.0},
          {"range_within_2sigma_fraction",
           s.range_samples > 0 ? double(s.range_within_2sigma) / s.range_samples : 0.0},
          {"range_samples", s.range_samples},
          {"cpu_ms_per_frame", frames > 0 ? 1e3 * s.cpu_s / frames : 0.0},
          {"time_to_acquire_s", s.time_to_acquire_s()},
          {"setpoints_outside_limits", s.setpoints_outside_limits}};
}

ptz::bench::SuiteResult run_pipeline(const ptz::bench::SuiteArgs& args) {
  const double seconds = args.quick ? 25.0 : 60.0;
  const fs::path dir = fs::temp_directory_path() / ("ptztrack-bench-pipeline-" + std::to_string(getpid()));
  json realtime = realtime_run(seconds, dir);
  json virt = virtual_run(seconds);
  fs::remove_all(dir);
  json ratios;
  if (!realtime.contains("error")) {
    for (const char* k : {"pointing_err_slave_px_p50", "pointing_err_slave_px_p95",
                          "in_central_quarter_fraction", "range_within_2sigma_fraction",
                          "cpu_ms_per_frame", "time_to_acquire_s"}) {
      const double v = virt[k].get<double>();
      if (v != 0.0) ratios[k] = realtime[k].get<double>() / v;
    }
  }
  constexpr double kPublishedPixelRate = 810.0 * 610.0 * 30.0;
  const double pixel_rate = realtime.contains("fps_master")
                                ? 1280.0 * 800.0 * realtime["fps_master"].get<double>()
                                : 0.0;
  ptz::bench::SuiteResult r;
  r.json = {{"suite", "pipeline"},
            {"scenario", "sim/scenarios/default.toml"},
            {"runs", json::array({realtime, virt})},
            {"realtime_vs_virtual", ratios},
            {"master_pixel_rate_vs_published", pixel_rate / kPublishedPixelRate}};
  r.speed_axis = "CPU ms per frame";
  r.error_axis = "slave pointing error p95 (px)";
  for (const json* run : {&realtime, &virt}) {
    if (run->contains("cpu_ms_per_frame")) {
      r.points.push_back({"pipeline", (*run)["mode"], (*run)["cpu_ms_per_frame"].get<double>(),
                          (*run)["pointing_err_slave_px_p95"].get<double>()});
    }
  }
  return r;
}

}  // namespace

PTZ_BENCH_SUITE("pipeline",
                "the tracking loop: real time through the real protocols vs the virtual clock",
                run_pipeline);
