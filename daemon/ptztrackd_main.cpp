// ptztrackd: the tracking daemon. Modes: --config (the real-time loop over the rig's devices, as
// the systemd service runs it), --check-config (validate a configuration), --simulate (the whole
// tracking loop against the simulator's in-process devices on the virtual clock). docs/daemon.md.
#include <csignal>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <string>

#include "daemon/config.hpp"
#include "daemon/hardware.hpp"
#include "daemon/realtime_loop.hpp"
#include "daemon/rig_models.hpp"
#include "daemon/virtual_run.hpp"

namespace {

constexpr const char* kRelease = "0.1.0";
constexpr long kMaxOpencvThreads = 64;
constexpr long kMaxRtPriority = 99;  // SCHED_FIFO's range

void usage(std::ostream& out) {
  out << "usage: ptztrackd --config FILE [--duration S] [--track-log FILE] [--record DIR]\n"
         "                 [--record-root DIR] [--rt-priority N] [--vision-rt-priority N]\n"
         "                 [--opencv-threads N]\n"
         "                 run the rig (until SIGTERM, or for S seconds, then print a summary)\n"
         "       ptztrackd --check-config FILE   validate FILE and exit (0 if valid)\n"
         "       ptztrackd --simulate SCENARIO [--duration S]\n"
         "                 run the tracking loop on the simulator's virtual clock and print the\n"
         "                 selected target's range beside the simulator's truth, then a summary\n"
         "       ptztrackd --version\n";
}

int simulate(const std::string& scenario, double duration_s) {
  ptz::daemon::VirtualRunOptions options;
  options.scenario_path = scenario;
  options.duration_s = duration_s;
  double last_print_s = -1.0;
  const auto summary = ptz::daemon::run_virtual_pipeline(
      options, [&](const ptz::daemon::VirtualSample& s) {
        if (s.time_s - last_print_s < 0.5) return;  // two lines a second
        last_print_s = s.time_s;
        constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;
        // One line format; a missing range or an unmatched truth prints "(none)", not zeros.
        char range[48] = "  (none)          ";
        if (s.has_range) {
          std::snprintf(range, sizeof range, "%7.1f +- %5.1f m", s.range_m, s.range_sigma_m);
        }
        char truth[96] = "  (none)";
        if (s.truth_matched) {
          std::snprintf(truth, sizeof truth, "%7.1f m  slave_err=%5.1f px%s", s.true_range_m,
                        s.pointing_error_px, s.in_central_quarter ? "" : " (outside central quarter)");
        }
        std::printf("TRACK t=%6.2fs id=%llu az=%8.3f el=%7.3f range=%s  true=%s\n", s.time_s,
                    static_cast<unsigned long long>(s.track_id),
                    s.direction.azimuth_rad * kRadToDeg, s.direction.elevation_rad * kRadToDeg,
                    range, truth);
        std::fflush(stdout);
      });
  const double central = summary.slave_frames_after_acquisition > 0
                             ? double(summary.in_central_quarter) / summary.slave_frames_after_acquisition
                             : 0.0;
  const double ranged = summary.range_samples > 0
                            ? double(summary.range_within_2sigma) / summary.range_samples
                            : 0.0;
  std::printf(
      "\nsummary (virtual clock, %.0f s simulated in %.1f s wall, %.1f s CPU):\n"
      "  time to acquire            %.2f s\n"
      "  target in central quarter  %.1f %% of %d slave frames after acquisition\n"
      "  pointing error (slave px)  p50 %.1f  p95 %.1f\n"
      "  range within 2 sigma       %.1f %% of %d samples (%llu refused as inconsistent)\n"
      "  set-points outside limits  %d\n"
      "  frames                     master %llu, slave %llu (virtual: no drops)\n",
      duration_s, summary.wall_s, summary.cpu_s, summary.time_to_acquire_s(), 100.0 * central,
      summary.slave_frames_after_acquisition, summary.pointing_error_p50_px,
      summary.pointing_error_p95_px, 100.0 * ranged, summary.range_samples,
      static_cast<unsigned long long>(summary.ranges_gated), summary.setpoints_outside_limits,
      static_cast<unsigned long long>(summary.master_frames),
      static_cast<unsigned long long>(summary.slave_frames));
  return summary.acquired_s >= 0 && summary.setpoints_outside_limits == 0 ? 0 : 1;
}

}  // namespace

ptz::daemon::RealtimeDaemon* g_daemon = nullptr;
void on_signal(int) {
  if (g_daemon != nullptr) g_daemon->stop();
}

int run_rig(const ptz::daemon::Config& config, ptz::daemon::RealtimeOptions options) {
  ptz::daemon::HardwareOptions hw;
  hw.control_rate_hz = config.service.control_rate_hz;
  hw.realtime_priority = options.realtime_priority;
  ptz::daemon::RealtimeDaemon daemon(config, ptz::daemon::open_rig_hardware(config, hw),
                                     ptz::daemon::load_pipeline_models(config), options);
  g_daemon = &daemon;
  std::signal(SIGTERM, on_signal);
  std::signal(SIGINT, on_signal);
  daemon.start();
  std::fprintf(stderr, "ptztrackd: tracking; clients on %s:%u, metrics on %s:%u\n",
               config.outputs.client.bind_address.c_str(), daemon.client_port(),
               config.outputs.metrics.bind_address.c_str(), daemon.metrics_port());
  const ptz::daemon::RealtimeSummary s = daemon.run();
  g_daemon = nullptr;
  std::string faults;
  for (const auto& f : s.faults) faults += (faults.empty() ? "" : "; ") + f;
  std::printf(
      "{\"mode\":\"realtime\",\"seconds\":%.1f,\"latency_p50_ms\":%.2f,"
      "\"latency_p99_ms\":%.2f,\"vision_p50_ms\":%.2f,\"vision_p99_ms\":%.2f,"
      "\"realtime_granted\":%s,\"fps_master\":%.2f,\"fps_slave\":%.2f,"
      "\"master_frames\":%llu,\"slave_frames\":%llu,\"dropped\":%llu,"
      "\"drop_fraction\":%.4f,\"control_overruns\":%llu,\"control_cycles\":%llu,"
      "\"setpoints_outside_limits\":%llu,\"ranges_gated\":%llu,\"drive_recoveries\":%llu,"
      "\"zoom_recoveries\":%llu,\"heartbeat_gap_max_ms\":%.1f,"
      "\"cpu_ms_per_frame\":%.2f,\"recorded_frames\":%llu,"
      "\"record_dropped_frames\":%llu,\"recorded_mb\":%.1f,\"cpu_s\":%.2f,\"faults\":\"%s\"}\n",
      s.wall_s, s.latency_p50_ms, s.latency_p99_ms, s.vision_p50_ms, s.vision_p99_ms,
      s.realtime_granted ? "true" : "false", s.fps_master, s.fps_slave,
      static_cast<unsigned long long>(s.master_frames),
      static_cast<unsigned long long>(s.slave_frames),
      static_cast<unsigned long long>(s.master_dropped + s.slave_dropped + s.camera_missing),
      s.drop_fraction(), static_cast<unsigned long long>(s.control_overruns),
      static_cast<unsigned long long>(s.control_cycles),
      static_cast<unsigned long long>(s.setpoints_outside_limits),
      static_cast<unsigned long long>(s.ranges_gated),
      static_cast<unsigned long long>(s.drive_recoveries),
      static_cast<unsigned long long>(s.zoom_recoveries), s.heartbeat_gap_max_ms,
      s.cpu_ms_per_frame, static_cast<unsigned long long>(s.recorded_frames),
      static_cast<unsigned long long>(s.record_dropped_frames), s.recorded_mb, s.cpu_s,
      faults.c_str());
  std::fflush(stdout);
  return s.setpoints_outside_limits == 0 ? 0 : 1;
}

int main(int argc, char** argv) {
  std::string config_file, scenario;
  double duration_s = 60.0;
  bool duration_given = false;
  bool check_only = false;
  ptz::daemon::RealtimeOptions rt;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if ((arg == "--config" || arg == "--check-config") && i + 1 < argc) {
      check_only = arg == "--check-config";
      config_file = argv[++i];
    } else if (arg == "--simulate" && i + 1 < argc) {
      scenario = argv[++i];
    } else if (arg == "--duration" && i + 1 < argc) {
      char* end = nullptr;
      duration_s = std::strtod(argv[++i], &end);
      if (*end != '\0' || !(duration_s > 0.0)) {
        std::cerr << "ptztrackd: --duration needs a positive number of seconds\n";
        return 2;
      }
      duration_given = true;
    } else if (arg == "--track-log" && i + 1 < argc) {
      rt.track_log = argv[++i];
    } else if (arg == "--record" && i + 1 < argc) {
      rt.record_dir = argv[++i];
    } else if (arg == "--record-root" && i + 1 < argc) {
      rt.record_root = argv[++i];
    } else if ((arg == "--rt-priority" || arg == "--vision-rt-priority" ||
                arg == "--opencv-threads") &&
               i + 1 < argc) {
      const long max = arg == "--opencv-threads" ? kMaxOpencvThreads : kMaxRtPriority;
      char* end = nullptr;
      const long n = std::strtol(argv[++i], &end, 10);
      if (*end != '\0' || n < 0 || n > max) {
        std::cerr << "ptztrackd: " << arg << " needs 0.." << max << "\n";
        return 2;
      }
      (arg == "--rt-priority"          ? rt.realtime_priority
       : arg == "--vision-rt-priority" ? rt.vision_realtime_priority
                                       : rt.opencv_threads) = static_cast<int>(n);
    } else if (arg == "--version") {
      std::cout << "ptztrackd " << kRelease << "\n";
      return 0;
    } else if (arg == "-h" || arg == "--help") {
      usage(std::cout);
      return 0;
    } else {
      std::cerr << "ptztrackd: unknown argument '" << arg << "'\n";
      usage(std::cerr);
      return 2;
    }
  }
  if (!scenario.empty()) {
    try {
      return simulate(scenario, duration_s);
    } catch (const std::exception& e) {
      std::cerr << "ptztrackd: " << e.what() << "\n";
      return 1;
    }
  }
  if (config_file.empty()) {
    usage(std::cerr);
    return 2;
  }
  try {
    const ptz::daemon::Config config = ptz::daemon::load_config(config_file);
    if (check_only) {
      std::cout << config_file << ": ok\n";
      return 0;
    }
    rt.duration_s = duration_given ? duration_s : 0.0;
    rt.release = kRelease;
    return run_rig(config, rt);
  } catch (const std::exception& e) {
    std::cerr << "ptztrackd: " << e.what() << "\n";
    return 1;
  }
}
