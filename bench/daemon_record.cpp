// ptztrack-bench record: recording throughput of `ptztrackd --record DIR` while it tracks, both
// 1280x800 Mono8 cameras at 30 fps (goal: no frame lost to the recorder in 60 s, disk MB/s and
// CPU). ptztrack-sim serves the default scenario and the unmodified ptztrackd (config/sim.toml)
// tracks it through GigE Vision, CANopen and Modbus in a private network namespace, exactly as in
// the pipeline suite, with --record into a folder under the temp directory. The recording is read
// back (every record's CRC checked, frames counted per camera) and then deleted.
//
//   ptztrack-bench record [--quick] --json     (60 s; --quick 15 s)
//   PTZ_BENCH_RECORD_SECONDS=S overrides the duration, PTZ_BENCH_RECORD_DIR the parent folder.
//
// JSON: seconds, frames the camera drivers delivered, frames recorded / lost to the recorder
// (queue full), recorded MB and MB/s (per wall second of the daemon's run), daemon CPU s (process,
// over its run: vision + control + recorder threads) and the simulator's, and the read-back counts.
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>

#include "bench/bench.hpp"
#include "bench/daemon_rig.hpp"
#include "sim/recording/reader.hpp"

namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

constexpr double kFullSeconds = 60.0;
constexpr double kQuickSeconds = 15.0;
constexpr double kSimExtraSeconds = 60.0;  // the simulator outlives the daemon (start-up, park)
constexpr double kBytesPerMb = 1e6;

using ptz::bench::bin_dir;
using ptz::bench::slurp;

// The last JSON object line of a process's stdout (its summary), or null.
json last_json_line(const fs::path& p) {
  std::ifstream in(p);
  json last;
  for (std::string line; std::getline(in, line);) {
    if (line.empty() || line.front() != '{') continue;
    try {
      last = json::parse(line);
    } catch (const json::exception&) {
    }
  }
  return last;
}

// Sum of "delivered N" over the daemon's per-camera lines on stderr (frames the drivers handed on).
std::uint64_t delivered_frames(const std::string& daemon_err) {
  static const std::regex kDelivered(R"(ptztrackd: camera \S+: delivered (\d+))");
  std::uint64_t sum = 0;
  for (auto it = std::sregex_iterator(daemon_err.begin(), daemon_err.end(), kDelivered);
       it != std::sregex_iterator(); ++it) {
    sum += std::stoull((*it)[1].str());
  }
  return sum;
}

json read_back(const fs::path& dir) {
  namespace rec = ptz::sim::recording;
  const auto t0 = std::chrono::steady_clock::now();
  rec::RecordingReader reader(dir.string());
  rec::Record r;
  std::uint64_t frames[2] = {0, 0}, axis = 0, text = 0, bytes = 0;
  while (reader.next(&r)) {
    bytes += sizeof(rec::RecordHeader) + r.payload.size();
    if (r.type() == rec::RecordType::kFrame && r.header.stream < 2) ++frames[r.header.stream];
    else if (r.type() == rec::RecordType::kAxisSample) ++axis;
    else if (r.type() == rec::RecordType::kText) ++text;
  }
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return {{"segments", reader.segments().size()},
          {"frames_master", frames[0]},
          {"frames_slave", frames[1]},
          {"axis_samples", axis},
          {"text_records", text},
          {"mb", static_cast<double>(bytes) / kBytesPerMb},
          {"intact", reader.stop_reason().empty()},
          {"stop_reason", reader.stop_reason()},
          {"read_s", s}};
}

json record_run(double seconds, const fs::path& dir) {
  const std::string src = PTZ_SOURCE_DIR, bin = bin_dir();
  if (const std::string e = ptz::bench::write_sim_rig_config(dir); !e.empty()) {
    return {{"error", e}};
  }
  const std::string d = dir.string();
  const std::string script =
      "set -e; '" + bin + "/ptztrack-sim' --scenario '" + src +
      "/sim/scenarios/default.toml' --duration " +
      std::to_string(static_cast<int>(seconds + kSimExtraSeconds)) + " > '" + d + "/sim.out' 2> '" +
      d + "/sim.err' & sim=$!; "
      "for i in $(seq 1 240); do grep -q 'drive slave_tilt:' '" + d +
      "/sim.err' && break; sleep 0.5; done; '" + bin + "/ptztrackd' --config '" + d +
      "/ptztrackd.toml' --duration " + std::to_string(seconds) + " --record '" + d +
      "/recording' > '" + d + "/daemon.out' 2> '" + d +
      "/daemon.err' || rc=$?; kill -INT $sim 2>/dev/null || true; wait $sim || sim_rc=$?; "
      "echo \"sim_status ${sim_rc:-0}\" >> '" + d + "/sim.err'; exit ${rc:-0}";
  std::ofstream(dir / "run.sh") << script << "\n";
  const std::string cmd = src + "/tools/netns.sh bash '" + (dir / "run.sh").string() + "'";
  if (std::system(cmd.c_str()) != 0) {
    return {{"error", "ptztrackd failed: " + slurp(dir / "daemon.err")}};
  }
  const json daemon = last_json_line(dir / "daemon.out");
  const json sim = last_json_line(dir / "sim.out");
  if (daemon.is_null()) return {{"error", "no ptztrackd summary: " + slurp(dir / "daemon.err")}};
  const std::string daemon_err = slurp(dir / "daemon.err");
  const double wall = daemon.value("seconds", seconds);
  const double mb = daemon.value("recorded_mb", 0.0);
  const std::uint64_t delivered = delivered_frames(daemon_err);
  const std::uint64_t recorded = daemon.value("recorded_frames", 0ull);
  std::uintmax_t on_disk = 0;
  for (const auto& e : fs::directory_iterator(dir / "recording")) {
    if (e.is_regular_file()) on_disk += e.file_size();
  }
  const std::string sim_err = slurp(dir / "sim.err");
  const size_t st = sim_err.rfind("sim_status ");
  json out = {{"seconds", wall},
              {"frames_delivered", delivered},
              {"frames_recorded", recorded},
              {"frames_lost_to_recorder", daemon.value("record_dropped_frames", 0ull)},
              {"frames_not_recorded", delivered > recorded ? delivered - recorded : 0},
              {"recorded_mb", mb},
              {"mb_per_s", wall > 0 ? mb / wall : 0.0},
              {"disk_mb", static_cast<double>(on_disk) / kBytesPerMb},
              {"fps_master", daemon.value("fps_master", 0.0)},
              {"fps_slave", daemon.value("fps_slave", 0.0)},
              {"daemon_dropped", daemon.value("dropped", 0ull)},
              {"daemon_cpu_s", daemon.value("cpu_s", 0.0)},
              {"daemon_cpu_fraction_of_one_core", wall > 0 ? daemon.value("cpu_s", 0.0) / wall : 0.0},
              {"daemon_cpu_ms_per_frame", daemon.value("cpu_ms_per_frame", 0.0)},
              {"latency_p99_ms", daemon.value("latency_p99_ms", 0.0)},
              {"sim_cpu_s", sim.is_null() ? 0.0 : sim.value("cpu_s", 0.0)},
              {"sim_exit_status",
               st == std::string::npos ? -1 : std::atoi(sim_err.c_str() + st + 11)}};
  out["read_back"] = read_back(dir / "recording");
  return out;
}

ptz::bench::SuiteResult run_record(const ptz::bench::SuiteArgs& args) {
  double seconds = args.quick ? kQuickSeconds : kFullSeconds;
  if (const char* s = std::getenv("PTZ_BENCH_RECORD_SECONDS")) seconds = std::atof(s);
  const char* parent = std::getenv("PTZ_BENCH_RECORD_DIR");
  const fs::path dir = (parent ? fs::path(parent) : fs::temp_directory_path()) /
                       ("ptztrack-bench-record-" + std::to_string(getpid()));
  json run;
  try {
    run = record_run(seconds, dir);
  } catch (const std::exception& e) {
    run = {{"error", e.what()}};
  }
  std::error_code ec;
  fs::remove_all(dir, ec);  // ~4 GB per minute
  ptz::bench::SuiteResult r;
  r.json = {{"suite", "record"},
            {"scenario", "sim/scenarios/default.toml"},
            {"cameras", "2 x 1280x800 Mono8 @ 30 fps"},
            {"goal", "0 frames lost to the recorder in 60 s"},
            {"run", run}};
  if (run.contains("frames_lost_to_recorder")) {
    r.json["goal_met"] = seconds >= kFullSeconds && run["frames_lost_to_recorder"] == 0 &&
                         run["read_back"].value("intact", false);
  }
  r.speed_axis = "daemon CPU ms per frame (recording on)";
  r.error_axis = "frames lost to the recorder + 1";
  if (run.contains("daemon_cpu_ms_per_frame")) {
    r.points.push_back({"record", "ptztrackd --record",
                        run["daemon_cpu_ms_per_frame"].get<double>(),
                        1.0 + run["frames_lost_to_recorder"].get<double>()});
  }
  return r;
}

}  // namespace

PTZ_BENCH_SUITE("record",
                "ptztrackd --record throughput: both 1 MP cameras at 30 fps while tracking",
                run_record);
