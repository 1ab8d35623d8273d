// ptztrackd's real-time loop over the rig's devices (docs/daemon.md#threads):
//
//   capture.master / capture.slave  take_latest() from the camera driver -> frame mailbox
//   vision.master                   mailbox -> TrackingPipeline::on_master_frame (detect, track, select)
//   vision.slave                    mailbox -> on_slave_frame (locate, close the loop, range) -> outputs
//   control                         fixed rate, absolute deadlines, SCHED_FIFO where permitted: read
//                                   every axis, feed the encoder samples, control_step, write the
//                                   slave set-point, master re-centring moves, operator commands
//   io                              client protocol (TRACK/RIG/HEALTH), Cursor-on-Target, metrics
//                                   gauges, systemd notify and watchdog
//
// Mailboxes hold the latest value (a newer frame replaces an unprocessed one and counts a drop).
// The pipeline locks its own state briefly (daemon/pipeline.hpp); the control cycle only copies
// the published control input and never waits for a frame. Modbus axes run their transactions on
// their own threads (drivers/async_axis.hpp), so no bus round trip blocks the cycle either.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "daemon/config.hpp"
#include "daemon/hardware.hpp"
#include "daemon/pipeline.hpp"

namespace ptz::daemon {

struct RealtimeOptions {
  double duration_s = 0.0;           // 0: until stop() (SIGTERM)
  // SCHED_FIFO priorities where permitted (0: none): control, bus and camera threads at
  // realtime_priority; master vision at vision_realtime_priority, below them and above every
  // normal process (so the frame-to-set-point latency does not depend on what else the machine
  // runs); slave vision one below master vision, which the set-point latency runs through.
  int realtime_priority = 20;
  int vision_realtime_priority = 10;
  // OpenCV's worker threads (cv::setNumThreads; 0: its default pool). 1: each vision thread runs
  // its OpenCV calls itself. The two vision threads already fill a 2-core rig computer, and pool
  // workers would inherit a vision thread's SCHED_FIFO priority and spin waiting for work.
  int opencv_threads = 1;
  double master_move_interval_s = 1.0;  // at most one master re-centring move per interval
  double camera_lost_after_s = 0.5;  // no frame for this long: hold the slave, report the fault
  std::string track_log;             // write every TRACK line here as well ("" = no)
  std::string record_dir;            // record frames, encoder samples and outputs here ("" = no)
  // Where RECORD requests from clients put their recordings ("" refuses them).
  std::string record_root = "/var/lib/ptztrack/recordings";
  std::uint64_t record_budget_bytes = 8ull << 30;  // disk budget (oldest segments dropped)
  std::string release = "0.1.0";
};

// What the run measured (HEALTH reports the same figures live).
struct RealtimeSummary {
  double wall_s = 0.0, cpu_s = 0.0;
  std::uint64_t master_frames = 0, slave_frames = 0;      // processed by vision
  std::uint64_t master_dropped = 0, slave_dropped = 0;    // replaced in a mailbox unprocessed
  std::uint64_t camera_missing = 0;                       // lost or incomplete at the driver
  std::uint64_t control_cycles = 0, control_overruns = 0;
  std::uint64_t setpoints_outside_limits = 0;             // must stay 0
  std::uint64_t ranges_gated = 0;  // ranges refused as inconsistent with the track's recent ones
  std::uint64_t drive_recoveries = 0;  // communication faults cleared by the daemon
  std::uint64_t zoom_recoveries = 0;   // lost zoom drives set up again (zoom loop)
  double heartbeat_gap_max_ms = 0.0;   // longest gap between master heartbeats on any CAN bus
  double latency_p50_ms = -1.0, latency_p99_ms = -1.0;    // frame arrival -> slave set-point
  double vision_p50_ms = -1.0, vision_p99_ms = -1.0;      // frame arrival -> master frame processed
  bool realtime_granted = false;                          // the control thread got SCHED_FIFO
  double fps_master = 0.0, fps_slave = 0.0;
  double cpu_ms_per_frame = 0.0;
  std::vector<std::string> faults;                        // every fault seen, in order
  std::uint64_t recorded_frames = 0, record_dropped_frames = 0;  // --record
  double recorded_mb = 0.0;
  double drop_fraction() const;
};

class RealtimeDaemon {
 public:
  // Takes the devices and models; nothing is started yet.
  RealtimeDaemon(Config config, RigHardware hardware, PipelineModels models, RealtimeOptions options);
  ~RealtimeDaemon();
  RealtimeDaemon(const RealtimeDaemon&) = delete;
  RealtimeDaemon& operator=(const RealtimeDaemon&) = delete;

  // Configures and enables every device, starts the outputs and the threads, then READY=1.
  // Throws std::runtime_error naming the device on failure (after deactivating what was started).
  void start();
  // Blocks until the duration ends or stop() is called; then STOPPING=1, parks within the
  // configured time, disables the drives and stops every thread. Returns the summary.
  RealtimeSummary run();
  // Async-signal-safe: asks run() to return.
  void stop() { stop_requested_.store(true); }

  std::uint16_t client_port() const;
  std::uint16_t metrics_port() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::atomic<bool> stop_requested_{false};
};

}  // namespace ptz::daemon
