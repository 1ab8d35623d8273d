#include "daemon/realtime_loop.hpp"

#include <sys/resource.h>
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <mutex>
#include <nlohmann/json.hpp>
#include <opencv2/core/utility.hpp>
#include <optional>
#include <shared_mutex>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "control/axis_limiter.hpp"
#include "core/angles.hpp"
#include "core/geodesy.hpp"
#include "daemon/cot.hpp"
#include "daemon/drive_recovery.hpp"
#include "daemon/http_metrics.hpp"
#include "daemon/loop_monitor.hpp"
#include "daemon/metrics.hpp"
#include "daemon/protocol.hpp"
#include "daemon/sd_notify.hpp"
#include "daemon/tcp_server.hpp"
#include "daemon/watchdog.hpp"
#include "drivers/axis_recovery.hpp"
#include "drivers/canopen/canopen_bus.hpp"
#include "drivers/realtime.hpp"
#include "sim/recording/recorder.hpp"

namespace ptz::daemon {
namespace {

using json = nlohmann::json;
using Clock = std::chrono::steady_clock;
constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;
constexpr std::int64_t kNsPerS = 1'000'000'000;
// Recording stream of the zoom axis (zoom loop): after the four pan/tilt axes (docs/recording.md).
constexpr std::uint16_t kZoomAxisStream = 4;
// A zoom set-point within this many counts of the last one is not sent again.
constexpr double kZoomCommandDeadbandCounts = 1.0;

std::int64_t now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch()).count();
}

std::int64_t unix_now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

double cpu_seconds() {
  rusage u{};
  ::getrusage(RUSAGE_SELF, &u);
  return u.ru_utime.tv_sec + u.ru_stime.tv_sec + 1e-6 * (u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

// Latest-frame mailbox between a capture thread and a vision thread. Frames are swapped, never
// copied: three Frame objects circulate and their buffers are reused.
class FrameMailbox {
 public:
  void put(drivers::Frame* frame) {
    {
      std::lock_guard lock(mutex_);
      if (fresh_) ++dropped_;
      std::swap(slot_, *frame);
      fresh_ = true;
    }
    ready_.notify_one();
  }
  bool take(drivers::Frame* out, std::chrono::milliseconds timeout) {
    std::unique_lock lock(mutex_);
    if (!ready_.wait_for(lock, timeout, [&] { return fresh_; })) return false;
    std::swap(slot_, *out);
    fresh_ = false;
    return true;
  }
  std::uint64_t dropped() const {
    std::lock_guard lock(mutex_);
    return dropped_;
  }

 private:
  mutable std::mutex mutex_;
  std::condition_variable ready_;
  drivers::Frame slot_;
  bool fresh_ = false;
  std::uint64_t dropped_ = 0;
};

// Samples for p50/p99 without allocating in the control cycle: a fixed ring of the last N.
class LatencyRing {
 public:
  explicit LatencyRing(size_t capacity) : values_(capacity) {}
  void add(double v) {
    const std::uint64_t i = count_.fetch_add(1, std::memory_order_relaxed);
    values_[i % values_.size()] = static_cast<float>(v);
  }
  // Percentiles of what the ring holds (I/O thread; tolerates a concurrent writer).
  std::pair<double, double> p50_p99() const {
    const std::uint64_t n = std::min<std::uint64_t>(count_.load(), values_.size());
    if (n == 0) return {-1.0, -1.0};
    std::vector<float> v(values_.begin(), values_.begin() + static_cast<std::ptrdiff_t>(n));
    std::sort(v.begin(), v.end());
    return {v[n / 2], v[std::min<std::uint64_t>(n - 1, (n * 99) / 100)]};
  }

 private:
  std::vector<float> values_;
  std::atomic<std::uint64_t> count_{0};
};

const char* drive_word(drivers::DriveState s) {
  switch (s) {
    case drivers::DriveState::kEnabled: return "enabled";
    case drivers::DriveState::kHoming: return "homing";
    case drivers::DriveState::kQuickStop: return "quick_stop";
    case drivers::DriveState::kFault: return "fault";
    case drivers::DriveState::kDisabled: return "disabled";
    case drivers::DriveState::kUnknown: break;
  }
  return "unknown";
}

// True when the thread now runs at SCHED_FIFO `priority` (false for 0: none asked).
bool try_realtime(int priority) { return priority > 0 && drivers::set_realtime_priority(priority); }

// Operator modes (requests from clients and SIGTERM).
enum class Mode : int { kTracking, kManual, kPark, kIdle };

// One selected-target sample from slave vision, for the I/O thread.
struct TrackSample {
  bool active = false;  // the open sample (open-sample lock)
  std::uint64_t seq = 0;
  std::uint64_t track_id = 0;
  std::int64_t exposure_ns = 0;
  std::int64_t unix_ns = 0;
  core::AzEl direction;
  TargetReport report;
  double quality = 0.0;
};

}  // namespace

double RealtimeSummary::drop_fraction() const {
  const double offered = static_cast<double>(master_frames + slave_frames + master_dropped +
                                             slave_dropped + camera_missing);
  return offered > 0 ? static_cast<double>(master_dropped + slave_dropped + camera_missing) / offered
                     : 0.0;
}

struct RealtimeDaemon::Impl {
  Impl(Config c, RigHardware hw, PipelineModels m, RealtimeOptions o)
      : config(std::move(c)), hardware(std::move(hw)), models(std::move(m)), options(std::move(o)),
        latencies(1 << 15),
        vision_times(1 << 15),
        local_frame(core::Geodetic{config.site.latitude_rad * kRadToDeg,
                                   config.site.longitude_rad * kRadToDeg, config.site.height_m}) {
    pipeline_options.pointing = config.pointing;
    pipeline_options.tracker.stationary_hold_s = config.tracking.stationary_hold_s;
    zoom_loop = config.zoom_loop() && hardware.slave.zoom != nullptr && models.slave_zoom_lens != nullptr;
    if (config.zoom_loop() && !zoom_loop) {
      throw std::runtime_error("zoom: [zoom] and slave.zoom are configured, but the zoom axis or "
                               "the slave's zoom lens model is missing");
    }
    if (!zoom_loop) models.slave_zoom_lens.reset();  // the slave then uses its fixed intrinsics
    make_pipeline();
    m_latency = &metrics.histogram("ptztrack_frame_to_setpoint_seconds",
                                   "Master frame arrival to the slave set-point using it",
                                   {0.002, 0.004, 0.006, 0.008, 0.011, 0.015, 0.02, 0.033, 0.05, 0.1});
    m_frames_master = &metrics.counter("ptztrack_frames_total", "Frames processed", "camera=\"master\"");
    m_frames_slave = &metrics.counter("ptztrack_frames_total", "Frames processed", "camera=\"slave\"");
    m_drops_master = &metrics.gauge("ptztrack_frames_dropped", "Frames dropped (mailbox + driver)",
                                    "camera=\"master\"");
    m_drops_slave = &metrics.gauge("ptztrack_frames_dropped", "Frames dropped (mailbox + driver)",
                                   "camera=\"slave\"");
    m_fps_master = &metrics.gauge("ptztrack_fps", "Frames processed per second", "camera=\"master\"");
    m_fps_slave = &metrics.gauge("ptztrack_fps", "Frames processed per second", "camera=\"slave\"");
    m_pointing_error = &metrics.gauge("ptztrack_pointing_error_slave_pixels",
                                      "Selected target's offset from the slave image centre");
    m_range_sigma = &metrics.gauge("ptztrack_range_sigma_meters", "1-sigma of the last range");
    m_overruns = &metrics.counter("ptztrack_control_overruns_total", "Control cycles that overran");
    m_frame_steps = &metrics.counter("ptztrack_control_frame_steps_total",
                                     "Set-points computed at once for a new master frame");
    m_cycles = &metrics.counter("ptztrack_control_cycles_total", "Control cycles run");
    m_heartbeat_gap = &metrics.gauge("ptztrack_can_heartbeat_gap_max_seconds",
                                     "Longest gap between two master heartbeats sent (drives stop "
                                     "after their consumer time, 50 ms)");
    m_recoveries =
        &metrics.counter("ptztrack_drive_recoveries_total",
                         "Communication faults the daemon cleared (fault reset, enabled)");
    m_limit_refusals = &metrics.counter("ptztrack_setpoints_outside_limits_total",
                                        "Set-points refused for leaving the soft limits");
    const char* names[] = {"master_pan", "master_tilt", "slave_pan", "slave_tilt"};
    for (int i = 0; i < 4; ++i) {
      m_drive_state[i] = &metrics.gauge("ptztrack_drive_state",
                                        "Drive state (0 unknown 1 disabled 2 enabled 3 homing 4 "
                                        "quick stop 5 fault)",
                                        std::string("axis=\"") + names[i] + "\"");
    }
    if (zoom_loop) {  // only with the zoom loop: the metrics are otherwise as before
      m_zoom_state = &metrics.gauge("ptztrack_drive_state",
                                    "Drive state (0 unknown 1 disabled 2 enabled 3 homing 4 "
                                    "quick stop 5 fault)",
                                    "axis=\"slave_zoom\"");
      m_zoom_position = &metrics.gauge("ptztrack_slave_zoom_counts",
                                       "Slave zoom axis position (encoder counts)");
      m_zoom_recoveries = &metrics.counter("ptztrack_zoom_recoveries_total",
                                           "Lost zoom drives the daemon set up again");
      m_zoom_focal = &metrics.gauge("ptztrack_slave_zoom_focal_goal_pixels",
                                    "Zoom policy's slave focal length goal");
    }
  }

  void make_pipeline() {
    if (pipeline) ranges_gated_before.fetch_add(pipeline->ranges_gated());  // the count runs on
    pipeline = std::make_unique<TrackingPipeline>(
        models, pipeline_options, cv::Size(config.master.camera.width, config.master.camera.height),
        tracking::pixel_format_from_string(config.master.camera.pixel_format));
  }

  void fault(const std::string& what) {
    std::lock_guard lock(faults_mutex);
    if (std::find(active_faults.begin(), active_faults.end(), what) == active_faults.end()) {
      active_faults.push_back(what);
      all_faults.push_back(what);
      std::fprintf(stderr, "ptztrackd: fault: %s\n", what.c_str());
    }
  }
  void clear_fault(const std::string& what) {
    std::lock_guard lock(faults_mutex);
    active_faults.erase(std::remove(active_faults.begin(), active_faults.end(), what),
                        active_faults.end());
  }
  std::vector<std::string> faults_now() {
    std::lock_guard lock(faults_mutex);
    return active_faults;
  }

  // --- threads -------------------------------------------------------------------------------
  void capture_loop(drivers::Camera* camera, int camera_index, FrameMailbox* box,
                    std::atomic<std::int64_t>* last_ns, int slot) {
    drivers::Frame frame;
    while (!stopping.load()) {
      monitor.check_in(slot, now_ns());
      if (!camera->take_latest(&frame, 100'000'000).is_ok()) continue;
      if (frame.status == drivers::FrameStatus::kFailed) continue;
      last_ns->store(now_ns());
      if (auto* r = live_recorder.load(std::memory_order_acquire)) {
        r->record_frame(static_cast<std::uint16_t>(camera_index), frame);
      }
      box->put(&frame);
    }
  }

  void master_vision_loop(int slot) {
    if (options.vision_realtime_priority > 0) try_realtime(options.vision_realtime_priority);
    drivers::Frame frame;
    while (!stopping.load()) {
      monitor.check_in(slot, now_ns());
      if (!master_box.take(&frame, std::chrono::milliseconds(100))) continue;
      const cv::Mat image(frame.height, frame.width, CV_8UC1, frame.data.data());
      std::shared_lock life(pipeline_life);
      if (pipeline->on_master_frame(image, frame.exposure_mid_ns)) {
        master_processed.fetch_add(1);
        pending_master_received_ns.store(frame.received_ns);
        vision_times.add(static_cast<double>(now_ns() - frame.received_ns) * 1e-6);
        {
          std::lock_guard lock(estimate_mutex);
          new_estimate = true;
        }
        estimate_ready.notify_one();
      }
      pipeline->cut_master_template();  // after the control thread has its estimate
      std::lock_guard lock(open_mutex);
      take_range();  // this master frame may complete the open slave sample's range
    }
  }

  // The open sample's range: the pipeline pairs a slave frame with the master frame exposed
  // nearest it, which may be processed after the slave frame (a provisional range until then).
  // Open-sample lock held (then the pipeline's state lock: always in this order).
  void take_range() {
    if (!open.active || pipeline->range_serial() == open_serial) return;
    const TargetReport report = pipeline->report_snapshot();
    open_serial = report.range_serial;
    if (report.range_time_ns != open.exposure_ns || report.track_id != open.track_id) return;
    open.report = report;
    open_has_range = report.has_range();
  }

  void publish(TrackSample sample, bool has_range) {
    if (!has_range) sample.report.triangulation = core::TriangulationStatus::kInvalidInput;
    if (has_range) {
      sample.direction = core::az_el_from_direction(
          sample.report.position_in_world - models.master_gimbal.world_from_base().translation());
    }
    {
      std::lock_guard lock(sample_mutex);
      sample.seq = ++sample_seq;
      latest_sample = sample;
    }
    sample_ready.notify_one();
  }

  void slave_vision_loop(int slot) {
    // One below master vision: when both wait for a core, the master frame goes first (the
    // frame-to-set-point latency runs through it).
    if (options.vision_realtime_priority > 1) try_realtime(options.vision_realtime_priority - 1);
    drivers::Frame frame;
    while (!stopping.load()) {
      monitor.check_in(slot, now_ns());
      if (!slave_box.take(&frame, std::chrono::milliseconds(100))) continue;
      const cv::Mat image(frame.height, frame.width, CV_8UC1, frame.data.data());
      TrackSample finished;
      bool finished_has_range = false, have_finished = false;
      std::shared_lock life(pipeline_life);
      slave_processed.fetch_add(1);
      {
        // A new slave frame closes the previous sample: its range is final now.
        std::lock_guard lock(open_mutex);
        if (open.active) {
          finished = open;
          finished_has_range = open_has_range;
          have_finished = true;
          open.active = false;
        }
      }
      std::optional<tracking::Track> selected;
      if (pipeline->on_slave_frame(image, frame.exposure_mid_ns)) {
        selected = pipeline->selected_track_snapshot();
      }
      // TRACK only while tracking: parked, parking or slewed by hand the slave does not follow
      // the target, and a track coasting on its prediction is not a measurement.
      if (selected && mode.load() == static_cast<int>(Mode::kTracking)) {
        std::lock_guard lock(open_mutex);
        open = TrackSample{};
        open.active = true;
        open.track_id = selected->id;
        open.exposure_ns = frame.exposure_mid_ns;
        open.unix_ns = unix_now_ns() - (now_ns() - frame.exposure_mid_ns);
        // Without a range: the track predicted to the exposure (the car moves ~85 mrad/s), from
        // the time its filter is at (a coasting track's is later than when it was last seen).
        open.direction = selected->filter.position_at(
            static_cast<double>(frame.exposure_mid_ns - selected->filter_time_ns) * 1e-9);
        open.report = pipeline->report_snapshot();
        open.quality = std::clamp(open.report.confidence, 0.0, 1.0);
        open_has_range = false;
        open_serial = 0;
        take_range();
      }
      life.unlock();
      if (have_finished) publish(finished, finished_has_range);
    }
  }

  // Each pan/tilt axis's mode while the daemon runs (master, master, slave, slave): the master
  // slews point to point, the slave follows a set-point every cycle. start() and recovery.
  static constexpr drivers::AxisMode kRigAxisModes[4] = {
      drivers::AxisMode::kProfilePosition, drivers::AxisMode::kProfilePosition,
      drivers::AxisMode::kCyclicSynchronousPosition, drivers::AxisMode::kCyclicSynchronousPosition};

  // The drive recovery, on recovery_thread (enabling waits for the drives; the control cycle must
  // not): each lost axis is configured again first; then each pan/tilt axis is reset if in fault,
  // enabled again and given its kRigAxisModes mode; it has succeeded once every one reads back
  // enabled (a polled axis's sample lags).
  void recover_drives() {
    const auto began = Clock::now();
    std::string error;
    try {
      drivers::Axis* axes[4] = {hardware.master.pan.get(), hardware.master.tilt.get(),
                                hardware.slave.pan.get(), hardware.slave.tilt.get()};
      // A drive its driver gave up is set up again as at start-up (configure(): a CANopen
      // drive's boot sequence, which also brings back a drive that restarted; a Modbus drive's
      // link and first reply), tried until it answers: the rig stays stopped meanwhile, however
      // long that is, or until the daemon stops.
      for (int i = 0; i < 4; ++i) {
        if (!latched_lost[i]) continue;
        std::string why;
        if (!retry_until_stopping([&] { axes[i]->configure(); }, &why)) {
          throw std::runtime_error(axes[i]->name() + ": still lost at shutdown (" + why + ")");
        }
      }
      for (int i = 0; i < 4; ++i) drivers::reenable_axis(*axes[i], kRigAxisModes[i]);
      const auto give_up = Clock::now() + std::chrono::seconds(2);
      for (drivers::Axis* a : axes) {
        for (drivers::AxisState s;;) {
          if (a->read(&s).is_ok() && s.drive_state == drivers::DriveState::kEnabled) break;
          if (Clock::now() > give_up) {
            throw std::runtime_error(a->name() + ": " + drive_word(s.drive_state) +
                                     " 2 s after it was enabled");
          }
          std::this_thread::sleep_for(std::chrono::milliseconds(5));
        }
      }
    } catch (const std::exception& e) {
      error = e.what();
    }
    const int outcome = error.empty() ? kRecoverySucceeded : kRecoveryFailed;
    {
      // For io, which reports it once control has joined this thread.
      std::lock_guard lock(latched_mutex);
      recovery_for_io.outcome = outcome;
      recovery_for_io.error = error;
      recovery_for_io.seconds = std::chrono::duration<double>(Clock::now() - began).count();
      recovery_for_io.set_up_again = std::find(std::begin(latched_lost), std::end(latched_lost),
                                               true) != std::end(latched_lost);
    }
    recovery_state.store(outcome, std::memory_order_release);
  }

  // Runs `step` every 0.5 s until it returns without throwing (true) or the daemon stops (false);
  // *why holds the last try's error.
  template <typename Step>
  bool retry_until_stopping(Step&& step, std::string* why) {
    while (!stopping.load()) {
      const auto next_try = Clock::now() + std::chrono::milliseconds(500);
      try {
        step();
        return true;
      } catch (const std::exception& e) {
        *why = e.what();
      }
      while (Clock::now() < next_try && !stopping.load()) {
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
      }
    }
    return false;
  }

  // The zoom drive's recovery, on zoom_recovery_thread: configure() again every 0.5 s until it
  // answers (or the daemon stops), then enable it in profile position. Unbudgeted (only the zoom
  // is held meanwhile); the fault is reported and cleared here, not by io.
  void recover_zoom(const std::string& why_lost) {
    const auto began = Clock::now();
    drivers::Axis& zoom = *hardware.slave.zoom;
    const std::string what = "drive slave.zoom: lost (" + why_lost + "), zoom not commanded";
    fault(what);
    std::string why;
    const bool back = retry_until_stopping(
        [&] {
          zoom.configure();
          drivers::reenable_axis(zoom, drivers::AxisMode::kProfilePosition);
        },
        &why);
    if (!back) {
      std::fprintf(stderr, "ptztrackd: %s: still lost at shutdown (%s)\n", zoom.name().c_str(),
                   why.c_str());
      zoom_recovery_state.store(kRecoveryFailed, std::memory_order_release);
      return;
    }
    clear_fault(what);
    m_zoom_recoveries->add();
    std::fprintf(stderr, "ptztrackd: zoom drive recovered in %.2f s (set up again, enabled)\n",
                 std::chrono::duration<double>(Clock::now() - began).count());
    zoom_recovery_state.store(kRecoverySucceeded, std::memory_order_release);
  }

  // Longest gap between two master heartbeats on any CAN bus so far (0 without CAN).
  double heartbeat_gap_max_s() const {
    std::int64_t gap = 0;
    for (const auto& entry : hardware.can_buses) {
      gap = std::max(gap, entry.second->counters().heartbeat_gap_max_ns.load());
    }
    return static_cast<double>(gap) * 1e-9;
  }

  // PTZ_TEST_STALL=heartbeat:AT_S:FOR_S: the master heartbeat on every CAN bus stops for FOR_S
  // (its drives then fault with EMCY 0x8130: the test of the drive recovery). Control thread.
  void heartbeat_injection(std::int64_t t) {
    for (StallInjection& stall : stalls) {
      if (stall.loop != "heartbeat" || stall.done || t - start_ns < stall.at_ns) continue;
      const bool silent = t - start_ns < stall.at_ns + stall.for_ns;
      for (auto& entry : hardware.can_buses) entry.second->set_heartbeat_enabled(!silent);
      stall.done = !silent;
    }
  }

  void control_loop(int slot) {
    realtime_granted = try_realtime(options.realtime_priority);
    const std::int64_t period = static_cast<std::int64_t>(1e9 / config.service.control_rate_hz);
    const double dt = 1.0 / config.service.control_rate_hz;
    drivers::Axis& mp = *hardware.master.pan;
    drivers::Axis& mt = *hardware.master.tilt;
    drivers::Axis& sp = *hardware.slave.pan;
    drivers::Axis& st = *hardware.slave.tilt;
    drivers::Axis* axes[4] = {&mp, &mt, &sp, &st};
    drivers::AxisState states[4];
    control::AxisLimiter manual_pan(limiter_options(sp.limits()));
    control::AxisLimiter manual_tilt(limiter_options(st.limits()));
    // The zoom loop (config.zoom_loop()): the policy on the selected track at zoom.command_rate_hz,
    // focal length -> zoom position through the lens model, a profile move of the zoom axis (its
    // transactions on the axis's own thread). Everything here is set up before the first cycle.
    drivers::Axis* zoom_axis = zoom_loop ? hardware.slave.zoom.get() : nullptr;
    const core::ZoomLens* zoom_lens = zoom_loop ? models.slave_zoom_lens.get() : nullptr;
    control::ZoomPolicyOptions zoom_options;
    if (zoom_loop) zoom_options = config.zoom->policy;
    double lens_min_focal = 0.0, lens_max_focal = 0.0;
    if (zoom_lens != nullptr) {
      const double f0 = zoom_lens->steps().front().pinhole.fx;
      const double f1 = zoom_lens->steps().back().pinhole.fx;
      lens_min_focal = std::min(f0, f1);
      lens_max_focal = std::max(f0, f1);
      // The policy's range within what the lens can do.
      zoom_options.min_focal_px = std::clamp(zoom_options.min_focal_px, lens_min_focal, lens_max_focal);
      zoom_options.max_focal_px = std::clamp(zoom_options.max_focal_px, lens_min_focal, lens_max_focal);
      if (!(zoom_options.min_focal_px < zoom_options.max_focal_px)) {
        zoom_options.min_focal_px = lens_min_focal;
        zoom_options.max_focal_px = lens_max_focal;
      }
    }
    control::ZoomPolicy zoom_policy(zoom_loop ? zoom_options : control::ZoomPolicyOptions{});
    const std::int64_t zoom_period =
        zoom_loop ? static_cast<std::int64_t>(1e9 / config.zoom->command_rate_hz) : 0;
    std::int64_t next_zoom_ns = 0;
    bool zoom_started = false, zoom_read_ok = false;
    double zoom_last_command = std::numeric_limits<double>::quiet_NaN();
    drivers::AxisState zoom_state;
    std::int64_t zoom_recorded_ns = 0;
    Mode last_mode = Mode::kIdle;
    std::uint64_t last_master_seen = 0;
    std::int64_t next_master_move_ns = 0;
    std::int64_t last_step_ns = now_ns();
    // A master frame just processed gets its slave set-point at once instead of at the next
    // cycle (half a period less latency on average): the same control step, with the time since
    // the last one as dt, between the fixed-rate cycles that read the drives.
    const bool debug_control = std::getenv("PTZ_DEBUG_CONTROL") != nullptr;  // read once, not per cycle
    const auto lost_after = static_cast<std::int64_t>(options.camera_lost_after_s * 1e9);
    auto cameras_ok_at = [&](std::int64_t t) {
      return t - last_master_frame_ns.load() < lost_after && t - last_slave_frame_ns.load() < lost_after;
    };
    // The slave set-point, never outside the soft limits; a tracking one from a master frame not
    // seen before gives a latency sample.
    auto send_slave = [&](double pan, double tilt, bool tracking, std::uint64_t master_seen,
                          std::int64_t master_received) {
      if (pan < sp.limits().min_rad || pan > sp.limits().max_rad || tilt < st.limits().min_rad ||
          tilt > st.limits().max_rad) {
        m_limit_refusals->add();  // never sent: the drives would refuse it anyway
        return;
      }
      sp.write_position(pan);
      st.write_position(tilt);
      slave_setpoint_pan.store(pan);
      slave_setpoint_tilt.store(tilt);
      if (tracking && master_seen != last_master_seen && master_received > 0) {
        const double latency_s = static_cast<double>(now_ns() - master_received) * 1e-9;
        m_latency->observe(latency_s);
        latencies.add(latency_s * 1e3);
        last_master_seen = master_seen;
      }
    };
    auto frame_step = [&](std::int64_t t) {
      if (static_cast<Mode>(mode.load()) != Mode::kTracking || last_mode != Mode::kTracking ||
          drive_fault_latched.load() || !cameras_ok_at(t)) {
        return;
      }
      control::PointingCommand cmd;
      std::uint64_t master_seen = 0;
      std::int64_t master_received = 0;
      {
        std::shared_lock life(pipeline_life);
        cmd = pipeline->control_step(t, static_cast<double>(t - last_step_ns) * 1e-9);
        master_seen = master_processed.load();
        master_received = pending_master_received_ns.load();
      }
      last_step_ns = t;
      m_frame_steps->add();
      send_slave(cmd.setpoint.pan_rad, cmd.setpoint.tilt_rad, true, master_seen, master_received);
    };
    std::int64_t deadline = now_ns();
    while (!stopping.load()) {
      deadline += period;
      for (;;) {
        {
          std::unique_lock lock(estimate_mutex);
          estimate_ready.wait_until(lock, Clock::time_point(std::chrono::nanoseconds(deadline)),
                                    [&] { return new_estimate || stopping.load(); });
          if (!new_estimate) break;  // the deadline: the regular cycle
          new_estimate = false;
        }
        if (now_ns() >= deadline) break;
        frame_step(now_ns());
      }
      std::int64_t t = now_ns();
      if (t - deadline > period) {
        m_overruns->add();
        deadline = t;  // skip the missed cycles instead of running them back to back
      }
      m_cycles->add();
      monitor.check_in(slot, t);
      for (StallInjection& stall : stalls) {
        if (stall.loop == "control" && !stall.done && t - start_ns >= stall.at_ns) {
          stall.done = true;  // fault injection for the watchdog test (docs/daemon.md)
          std::this_thread::sleep_for(std::chrono::nanoseconds(stall.for_ns));
        }
      }

      bool drive_fault = false;
      bool lost[4] = {};
      std::string lost_why[4];  // the driver's reason, for the fault report
      for (int i = 0; i < 4; ++i) {
        const drivers::CycleResult read = axes[i]->read(&states[i]);
        // A drive given up by its driver (no heartbeat or no replies, or out of operation): its
        // state is stale, so nothing the rig does may rest on it.
        lost[i] = read.status == drivers::CycleStatus::kDeactivate;
        if (lost[i]) {
          drive_fault = true;
          if (!drive_fault_latched.load()) lost_why[i] = read.error;  // only a new latch reports it
        }
        if (read.is_ok()) {
          if (auto* r = live_recorder.load(std::memory_order_acquire)) {
            r->record_axis(static_cast<std::uint16_t>(i), states[i]);
          }
          m_drive_state[i]->set(static_cast<double>(states[i].drive_state));
          axis_state[i].store(states[i].position_rad);
          axis_drive[i].store(static_cast<int>(states[i].drive_state));
        }
        if (states[i].drive_state == drivers::DriveState::kFault ||
            states[i].drive_state == drivers::DriveState::kQuickStop) {
          drive_fault = true;
        }
      }
      if (drive_fault && !drive_fault_latched.exchange(true)) {
        // Drive fault: stop the other axes and report (docs/daemon.md). The drives in fault now
        // are the cause (the others go to quick stop on our command). A communication fault (a
        // missed master heartbeat) is cleared here while the budget lasts; the operator clears
        // any other.
        const bool recover = drive_fault_clearable(states, lost) && recovery_budget.take(t);
        for (int i = 0; i < 4; ++i) latched_lost[i] = lost[i];
        {
          // io copies this when fault_from_control says so; control may latch again meanwhile.
          std::lock_guard lock(latched_mutex);
          for (int i = 0; i < 4; ++i) {
            latched_for_io.drive[i] = static_cast<int>(states[i].drive_state);
            latched_for_io.lost[i] = lost[i];
            latched_for_io.error[i] = lost[i] ? lost_why[i] : states[i].error_text;
          }
          latched_for_io.recovering = recover;
        }
        for (drivers::Axis* a : axes) a->quick_stop();
        fault_from_control.store(true, std::memory_order_release);
        if (recover) {
          recovery_state.store(kRecoveryRunning);
          recovery_thread = std::thread([this] { recover_drives(); });
        }
      }
      if (const int r = recovery_state.load(std::memory_order_acquire); r >= kRecoverySucceeded) {
        recovery_thread.join();
        recovery_state.store(kRecoveryIdle);
        if (r == kRecoverySucceeded) {
          {
            std::shared_lock life(pipeline_life);
            pipeline->restart_control();
          }
          m_recoveries->add();
          next_master_move_ns = 0;  // a master move the quick stop cut short goes on at once
          drive_fault_latched.store(false);
        }
        recovery_from_control.store(true, std::memory_order_release);
        continue;  // the states read above predate the recovery
      }
      heartbeat_injection(t);
      const bool cameras_ok = cameras_ok_at(now_ns());
      if (zoom_axis != nullptr) {
        // A zoom drive its driver gave up is set up again on zoom_recovery_thread (the pan/tilt
        // rig keeps tracking); the axis is not touched here until that has ended.
        if (zoom_recovery_state.load(std::memory_order_acquire) >= kRecoverySucceeded) {
          zoom_recovery_thread.join();
          zoom_recovery_state.store(kRecoveryIdle);
          zoom_last_command = std::numeric_limits<double>::quiet_NaN();  // send the next one
        }
        zoom_read_ok = false;
        if (zoom_recovery_state.load() == kRecoveryIdle) {
          const drivers::CycleResult zoom_read = zoom_axis->read(&zoom_state);
          zoom_read_ok = zoom_read.is_ok();
          if (zoom_read.status == drivers::CycleStatus::kDeactivate) {
            zoom_recovery_state.store(kRecoveryRunning);
            zoom_recovery_thread =
                std::thread([this, why = zoom_read.error] { recover_zoom(why); });
          }
        }
        if (zoom_read_ok) {
          zoom_position.store(zoom_state.position_rad);
          zoom_drive.store(static_cast<int>(zoom_state.drive_state));
          // Each sample once (the axis is read at most at 50 Hz, the cycle runs faster).
          auto* r = live_recorder.load(std::memory_order_acquire);
          if (r != nullptr && zoom_state.measured_at_ns != zoom_recorded_ns) {
            r->record_axis(kZoomAxisStream, zoom_state);  // encoder counts
            zoom_recorded_ns = zoom_state.measured_at_ns;
          }
        }
      }

      Mode m = static_cast<Mode>(mode.load());
      if (m == Mode::kTracking && restart_pipeline.exchange(false)) {
        std::unique_lock life(pipeline_life);  // waits for the vision threads' current frames
        make_pipeline();
      }
      control::PointingCommand cmd;
      std::optional<core::JointAngles> master_goal;
      std::uint64_t master_seen = 0;
      std::int64_t master_received = 0;
      {
        std::shared_lock life(pipeline_life);  // never waits: only this thread takes it exclusively
        // A lost axis's reading is stale (and stays so while its recovery sets it up again): a
        // gimbal pose built on it would be wrong, so the pipeline gets none for that gimbal (no
        // range and no TRACK rests on it).
        bool stale[4];
        for (int i = 0; i < 4; ++i) {
          stale[i] = lost[i] || (drive_fault_latched.load() && latched_lost[i]);
        }
        if (!stale[0] && !stale[1]) {
          pipeline->on_master_joints(states[0].measured_at_ns,
                                     {states[0].position_rad, states[1].position_rad});
        }
        if (!stale[2] && !stale[3]) {
          pipeline->on_slave_joints(states[2].measured_at_ns,
                                    {states[2].position_rad, states[3].position_rad});
        }
        if (zoom_read_ok) pipeline->on_slave_zoom(zoom_state.measured_at_ns, zoom_state.position_rad);
        if (m == Mode::kTracking) {
          if (const auto choice = select_request.exchange(kNoRequest); choice != kNoRequest) {
            pipeline->select(choice < 0 ? std::nullopt
                                        : std::optional<std::uint64_t>(static_cast<std::uint64_t>(choice)));
          }
          cmd = pipeline->control_step(t, static_cast<double>(t - last_step_ns) * 1e-9);
          last_step_ns = t;
          master_goal = pipeline->master_goal();
          master_seen = master_processed.load();
          master_received = pending_master_received_ns.load();
        }
      }
      if (drive_fault_latched.load()) {
        last_mode = m;
        continue;  // hold: nothing is commanded until the fault is cleared
      }
      if (m != last_mode) {
        const bool manual = m == Mode::kManual || m == Mode::kPark;
        manual_pan.reset(states[2].position_rad);
        manual_tilt.reset(states[3].position_rad);
        if (manual && m == Mode::kPark) {
          mp.set_mode(drivers::AxisMode::kProfilePosition);
          mt.set_mode(drivers::AxisMode::kProfilePosition);
          mp.write_position(std::clamp(config.service.park_pan_rad, mp.limits().min_rad, mp.limits().max_rad));
          mt.write_position(std::clamp(config.service.park_tilt_rad, mt.limits().min_rad, mt.limits().max_rad));
        }
        last_mode = m;
      }
      double pan = 0, tilt = 0;
      bool command_slave = false;
      if (m == Mode::kTracking) {
        if (cameras_ok) {
          pan = cmd.setpoint.pan_rad;
          tilt = cmd.setpoint.tilt_rad;
          command_slave = true;
        }
      } else if (m == Mode::kManual || m == Mode::kPark) {
        const double goal_pan = m == Mode::kPark ? config.service.park_pan_rad : manual_goal_pan.load();
        const double goal_tilt = m == Mode::kPark ? config.service.park_tilt_rad : manual_goal_tilt.load();
        pan = manual_pan.step(goal_pan, 0.0, dt);
        tilt = manual_tilt.step(goal_tilt, 0.0, dt);
        command_slave = true;
      }
      if (command_slave) send_slave(pan, tilt, m == Mode::kTracking, master_seen, master_received);
      if (debug_control && m_cycles->value() % 100 == 0) {
        std::fprintf(stderr, "ctl mode=%d cam=%d fault=%d status=%d sp=(%.4f %.4f) enc=(%.4f %.4f | %.4f %.4f) drv=(%d %d %d %d) goal=%d\n",
                     static_cast<int>(m), cameras_ok, drive_fault_latched.load(), static_cast<int>(cmd.status),
                     pan, tilt, states[0].position_rad, states[1].position_rad, states[2].position_rad,
                     states[3].position_rad, static_cast<int>(states[0].drive_state), static_cast<int>(states[1].drive_state),
                     static_cast<int>(states[2].drive_state), static_cast<int>(states[3].drive_state), master_goal.has_value());
      }
      if (zoom_axis != nullptr && zoom_read_ok && m == Mode::kTracking && cameras_ok &&
          t >= next_zoom_ns && zoom_state.drive_state == drivers::DriveState::kEnabled) {
        // From the zoom where it is (the first time), at most x(1 + max_focal_change_per_s) per s.
        if (!zoom_started) {
          if (const auto at = zoom_lens->intrinsics_at(zoom_state.position_rad)) {
            zoom_policy.reset(at->pinhole.fx);
            zoom_started = true;
          }
        }
        ZoomInput in;
        {
          std::shared_lock life(pipeline_life);
          in = pipeline->zoom_input();
        }
        const double step_s = static_cast<double>(zoom_period) * 1e-9;
        const double focal = in.has_track
                                 ? zoom_policy.step(in.angular_size_rad, in.angular_sigma_rad, step_s)
                                 : zoom_policy.focal_px();
        zoom_focal_goal.store(focal);
        if (zoom_started) {
          if (const auto goal = zoom_lens->zoom_for_focal(std::clamp(focal, lens_min_focal, lens_max_focal))) {
            const drivers::AxisLimits& l = zoom_axis->limits();
            const double position = std::clamp(*goal, l.min_rad, l.max_rad);
            // Set-points the drive rounds to the same count are not sent again.
            if (!(std::abs(position - zoom_last_command) < kZoomCommandDeadbandCounts)) {
              zoom_axis->write_position(position);
              zoom_last_command = position;
              zoom_setpoint.store(position);
            }
          }
        }
        next_zoom_ns = t + zoom_period;
      }
      if (m == Mode::kTracking && master_goal && cameras_ok && t >= next_master_move_ns) {
        const double gp = master_goal->pan_rad, gt = master_goal->tilt_rad;
        if (gp >= mp.limits().min_rad && gp <= mp.limits().max_rad && gt >= mt.limits().min_rad &&
            gt <= mt.limits().max_rad) {
          mp.write_position(gp);
          mt.write_position(gt);
          next_master_move_ns = t + static_cast<std::int64_t>(options.master_move_interval_s * 1e9);
        } else {
          m_limit_refusals->add();
        }
      }
    }
  }

  json track_json(const TrackSample& s) {
    json j = {{"class", "TRACK"},
              {"id", s.track_id},
              {"time", iso8601_utc(s.unix_ns)},
              {"mono_ns", s.exposure_ns},
              {"az_deg", s.direction.azimuth_rad * kRadToDeg},
              {"el_deg", s.direction.elevation_rad * kRadToDeg},
              {"quality", s.quality},
              {"selected", true}};
    const TargetReport& r = s.report;
    if (zoom_loop && std::isfinite(r.slave_zoom)) {  // the zoom this slave frame was seen at
      j["slave_zoom"] = r.slave_zoom;
      j["slave_focal_px"] = r.slave_focal_px;
    }
    if (r.has_range() && r.range_time_ns == s.exposure_ns) {
      j["range_m"] = r.range_m;
      j["range_sigma_m"] = r.range_sigma_m;
      const Eigen::Vector3d& p = r.position_in_world;
      j["enu_m"] = {p.x(), p.y(), p.z()};
      try {
        const core::GeodeticFix fix = local_frame.fix(p, r.covariance);
        j["lat_deg"] = fix.position.latitude_deg;
        j["lon_deg"] = fix.position.longitude_deg;
        j["hae_m"] = fix.position.height_m;
        j["ce_m"] = fix.error.ce90_m;
        j["le_m"] = fix.error.le90_m;
      } catch (const std::exception&) {
        // A covariance that is not positive semi-definite: position without error figures.
      }
      // Velocity: finite difference of positions of the same track, smoothed.
      if (have_last_position && last_position_track == s.track_id) {
        const double dts = static_cast<double>(s.exposure_ns - last_position_ns) * 1e-9;
        if (dts > 1e-3) {
          const Eigen::Vector3d v = (p - last_position) / dts;
          velocity = velocity_valid ? 0.8 * velocity + 0.2 * v : v;
          velocity_valid = true;
        }
      } else {
        velocity_valid = false;
      }
      last_position = p;
      last_position_ns = s.exposure_ns;
      last_position_track = s.track_id;
      have_last_position = true;
      if (velocity_valid) j["velocity_m_s"] = {velocity.x(), velocity.y(), velocity.z()};
      m_range_sigma->set(r.range_sigma_m);
    }
    return j;
  }

  json rig_json() {
    auto gimbal = [&](int pan, int tilt) {
      return json{{"pan_deg", axis_state[pan].load() * kRadToDeg},
                  {"tilt_deg", axis_state[tilt].load() * kRadToDeg},
                  {"drive", drive_word(static_cast<drivers::DriveState>(
                                std::max(axis_drive[pan].load(), axis_drive[tilt].load())))}};
    };
    json rig = {{"class", "RIG"}, {"master", gimbal(0, 1)}, {"slave", gimbal(2, 3)}};
    if (zoom_loop) {
      rig["slave"]["zoom"] = zoom_position.load();
      rig["slave"]["zoom_setpoint"] = zoom_setpoint.load();
      rig["slave"]["zoom_focal_goal_px"] = zoom_focal_goal.load();
    }
    return rig;
  }

  json health_json() {
    const auto [p50, p99] = latencies.p50_p99();
    const std::uint64_t drops = master_box.dropped() + slave_box.dropped() + driver_missing();
    json health = {{"class", "HEALTH"},       {"fps_master", fps_master},  {"fps_slave", fps_slave},
                   {"drops", drops},          {"latency_p50_ms", p50},     {"latency_p99_ms", p99},
                   {"overruns", m_overruns->value()}, {"faults", faults_now()}};
    // The live recording: its folder and what the writer has done so far (null: not recording).
    health["recording"] = nullptr;
    if (const auto* r = live_recorder.load(std::memory_order_acquire)) {
      const auto st = r->stats();
      std::lock_guard lock(recordings_mutex);
      health["recording"] = {{"dir", recording_dir},
                             {"frames", st.frames_written},
                             {"dropped_frames", st.frames_dropped},
                             {"mb", static_cast<double>(st.bytes_written) / 1e6}};
    }
    return health;
  }

  std::uint64_t driver_missing() const {
    std::uint64_t n = 0;
    for (const drivers::Camera* c : {hardware.master.camera.get(), hardware.slave.camera.get()}) {
      const drivers::CameraCounters k = c->counters();
      n += k.missing_frames + k.failed + k.incomplete;
    }
    return n;
  }

  void handle_request(TcpServer::ConnectionId id, const std::string& line, bool too_long) {
    if (too_long) {
      client_server->send(id, to_line(error_message("request longer than 4096 bytes")));
      return;
    }
    const ParsedRequest parsed = parse_request(line, token);
    if (!parsed.request) {
      client_server->send(id, to_line(error_message(parsed.error)));
      return;
    }
    std::visit(
        [&](const auto& r) {
          using T = std::decay_t<decltype(r)>;
          if constexpr (std::is_same_v<T, WatchRequest>) {
            std::lock_guard lock(clients_mutex);
            watching[id] = r.enable;
            client_server->send(id, to_line(ack_message("WATCH")));
          } else if constexpr (std::is_same_v<T, PollRequest>) {
            client_server->send(id, to_line(health_json()));
          } else if constexpr (std::is_same_v<T, SelectRequest>) {
            select_request.store(r.track_id);
            client_server->send(id, to_line(ack_message("SELECT")));
          } else if constexpr (std::is_same_v<T, SlewRequest>) {
            manual_goal_pan.store(r.pan_rad);
            manual_goal_tilt.store(r.tilt_rad);
            mode.store(static_cast<int>(Mode::kManual));
            client_server->send(id, to_line(ack_message("SLEW")));
          } else if constexpr (std::is_same_v<T, ParkRequest>) {
            mode.store(static_cast<int>(Mode::kPark));
            client_server->send(id, to_line(ack_message("PARK")));
          } else if constexpr (std::is_same_v<T, TrackingRequest>) {
            if (r.enable) {
              if (mode.exchange(static_cast<int>(Mode::kTracking)) != static_cast<int>(Mode::kTracking)) {
                restart_pipeline.store(true);
              }
            } else {
              mode.store(static_cast<int>(Mode::kIdle));
            }
            client_server->send(id, to_line(ack_message("TRACKING")));
          } else if constexpr (std::is_same_v<T, RecordRequest>) {
            const std::string failed = handle_record(r);
            client_server->send(id, to_line(failed.empty() ? ack_message("RECORD")
                                                            : error_message("RECORD: " + failed)));
          }
        },
        *parsed.request);
  }

  void broadcast_watchers(const std::string& line) {
    client_server->broadcast(line, [&](TcpServer::ConnectionId id) {
      std::lock_guard lock(clients_mutex);
      const auto it = watching.find(id);
      return it != watching.end() && it->second;
    });
  }

  void io_loop(int slot) {
    std::uint64_t last_seq = 0;
    std::int64_t next_health = now_ns() + kNsPerS;
    std::uint64_t last_mf = 0, last_sf = 0;
    std::int64_t last_rate_ns = now_ns();
    std::optional<CotSender>& cot = cot_sender;  // made in start()
    while (!stopping.load()) {
      monitor.check_in(slot, now_ns());
      TrackSample s;
      bool have = false;
      {
        std::unique_lock lock(sample_mutex);
        sample_ready.wait_for(lock, std::chrono::milliseconds(50), [&] { return sample_seq != last_seq; });
        if (sample_seq != last_seq) {
          s = latest_sample;
          last_seq = sample_seq;
          have = true;
        }
      }
      const std::int64_t t = now_ns();
      // Camera supervision: a camera without frames is a fault (the driver reconnects).
      const auto lost_after = static_cast<std::int64_t>(options.camera_lost_after_s * 1e9);
      if (t - last_master_frame_ns.load() > lost_after) fault("camera master: no frames");
      else clear_fault("camera master: no frames");
      if (t - last_slave_frame_ns.load() > lost_after) fault("camera slave: no frames");
      else clear_fault("camera slave: no frames");
      if (zoom_loop) {
        // A zoom drive out of `enabled` is no longer commanded (the pan/tilt rig keeps running).
        const auto zs = static_cast<drivers::DriveState>(zoom_drive.load());
        const bool zoom_faulted =
            zs == drivers::DriveState::kFault || zs == drivers::DriveState::kQuickStop;
        if (zoom_faulted) fault("drive slave.zoom: fault or quick stop, zoom held");
        else clear_fault("drive slave.zoom: fault or quick stop, zoom held");
      }
      if (fault_from_control.exchange(false, std::memory_order_acquire)) {
        // The drives that were in fault or quick stop when the control loop stopped the rig.
        const char* names[] = {"master.pan", "master.tilt", "slave.pan", "slave.tilt"};
        LatchedFault latched;
        {
          std::lock_guard lock(latched_mutex);
          latched = latched_for_io;
        }
        recovering_faults.clear();
        for (int i = 0; i < 4; ++i) {
          const int d = latched.drive[i];
          if (latched.lost[i] || d == static_cast<int>(drivers::DriveState::kFault) ||
              d == static_cast<int>(drivers::DriveState::kQuickStop)) {
            const std::string what =
                std::string("drive ") + names[i] + ": " +
                (latched.lost[i] ? "lost" : drive_word(static_cast<drivers::DriveState>(d))) +
                (latched.error[i].empty() ? "" : " (" + latched.error[i] + ")") +
                (latched.recovering ? ", recovering" : ", rig stopped");
            fault(what);
            if (latched.recovering) recovering_faults.push_back(what);
          }
        }
      }
      if (recovery_from_control.exchange(false, std::memory_order_acquire)) {
        RecoveryReport recovery;
        {
          std::lock_guard lock(latched_mutex);
          recovery = recovery_for_io;
        }
        for (const auto& what : recovering_faults) clear_fault(what);
        recovering_faults.clear();
        if (recovery.outcome == kRecoverySucceeded) {
          std::fprintf(stderr, "ptztrackd: drives recovered in %.2f s (%s, enabled), tracking on\n",
                       recovery.seconds, recovery.set_up_again ? "set up again" : "fault reset");
        } else {
          fault("drive recovery failed: " + recovery.error + ", rig stopped");
        }
      }
      if (have) {
        const json j = track_json(s);
        const std::string line = to_line(j);
        broadcast_watchers(line);
        if (track_log) {
          *track_log << line;
          track_log->flush();
        }
        if (auto* r = live_recorder.load(std::memory_order_acquire)) {
          r->record_text(sim::recording::TextStream::kDaemonOutput, s.exposure_ns,
                                line.substr(0, line.size() - 1));
        }
        const Eigen::Vector2d err(s.report.offset_pan_rad, s.report.offset_tilt_rad);
        m_pointing_error->set(err.norm() * (zoom_loop && std::isfinite(s.report.slave_focal_px)
                                                ? s.report.slave_focal_px
                                                : models.slave_camera->pinhole().fx));
        if (cot && j.contains("lat_deg")) {
          CotTrack c;
          c.uid = "ptztrack.track." + std::to_string(s.track_id);
          c.latitude_deg = j["lat_deg"];
          c.longitude_deg = j["lon_deg"];
          c.height_above_ellipsoid_m = j["hae_m"];
          if (j.contains("ce_m")) c.ce_m = j["ce_m"];
          if (j.contains("le_m")) c.le_m = j["le_m"];
          if (velocity_valid) {
            c.speed_m_s = std::hypot(velocity.x(), velocity.y());
            c.course_deg = std::fmod(std::atan2(velocity.x(), velocity.y()) * kRadToDeg + 360.0, 360.0);
          }
          c.time_unix_ns = s.unix_ns;
          cot->send(c);
        }
      }
      if (t >= next_health) {
        const double dt = static_cast<double>(t - last_rate_ns) * 1e-9;
        const std::uint64_t mf = master_processed.load(), sf = slave_processed.load();
        fps_master = static_cast<double>(mf - last_mf) / dt;
        fps_slave = static_cast<double>(sf - last_sf) / dt;
        last_mf = mf;
        last_sf = sf;
        last_rate_ns = t;
        m_fps_master->set(fps_master);
        m_fps_slave->set(fps_slave);
        m_drops_master->set(static_cast<double>(master_box.dropped()));
        m_drops_slave->set(static_cast<double>(slave_box.dropped()));
        if (!hardware.can_buses.empty()) m_heartbeat_gap->set(heartbeat_gap_max_s());
        if (zoom_loop) {
          m_zoom_state->set(static_cast<double>(zoom_drive.load()));
          if (const double z = zoom_position.load(); std::isfinite(z)) m_zoom_position->set(z);
          if (const double f = zoom_focal_goal.load(); std::isfinite(f)) m_zoom_focal->set(f);
        }
        broadcast_watchers(to_line(rig_json()));
        broadcast_watchers(to_line(health_json()));
        next_health += kNsPerS;
      }
    }
  }

  // --- lifecycle -----------------------------------------------------------------------------
  // The recording's manifest holds what replay and a person need: configuration, calibration,
  // cameras (stream index = camera index) and axes (stream index = axis index). docs/recording.md.
  // Starts recording into `dir` (which must not exist). Throws std::runtime_error naming it.
  void start_recorder(const std::string& dir) {
    auto text = [](const std::string& path) {
      std::ifstream in(path);
      std::stringstream ss;
      ss << in.rdbuf();
      return ss.str();
    };
    json cameras = json::array();
    for (const auto* c : {&config.master.camera, &config.slave.camera}) {
      cameras.push_back({{"name", cameras.empty() ? "master" : "slave"},
                         {"device", c->device},
                         {"width", c->width},
                         {"height", c->height},
                         {"pixel_format", c->pixel_format},
                         {"fps", c->fps},
                         {"exposure_s", c->exposure_us * 1e-6}});
    }
    json manifest = {{"source", "ptztrackd"},
                     {"release", options.release},
                     {"start_ns", now_ns()},
                     {"config_file", config.file},
                     {"config_toml", text(config.file)},
                     {"calibration_file", config.calibration_file},
                     {"calibration", text(config.calibration_file)},
                     {"slave_intrinsics_yaml", text(config.slave_intrinsics_file)},
                     {"cameras", cameras},
                     {"axes", json::array({"master_pan", "master_tilt", "slave_pan", "slave_tilt"})},
                     {"text_streams", {{"0", "daemon output (TRACK lines)"}}}};
    if (zoom_loop) {
      // The lens motor's samples (stream 4, encoder counts) and the lens model they select.
      manifest["axes"].push_back("slave_zoom");
      manifest["axis_units"] = json::array({"rad", "rad", "rad", "rad", "counts"});
      manifest["slave_zoom_lens_file"] = config.slave_zoom_lens_file;
      manifest["slave_zoom_lens"] = text(config.slave_zoom_lens_file);
    }
    sim::recording::RecorderOptions o;
    o.dir = dir;
    o.disk_budget_bytes = options.record_budget_bytes;
    std::lock_guard lock(recordings_mutex);
    if (live_recorder.load() != nullptr) {
      throw std::runtime_error("already recording into " + recording_dir);
    }
    recordings.push_back(std::make_unique<sim::recording::Recorder>(o, std::move(manifest)));
    recording_dir = dir;
    live_recorder.store(recordings.back().get(), std::memory_order_release);
    std::fprintf(stderr, "ptztrackd: recording into %s\n", dir.c_str());
  }

  // Stops the live recording, if any. Its queue is written on a thread of its own so that the
  // caller (the I/O thread) keeps answering; producers see no recorder from here on.
  bool stop_recorder() {
    std::lock_guard lock(recordings_mutex);
    sim::recording::Recorder* r = live_recorder.exchange(nullptr, std::memory_order_acq_rel);
    if (r == nullptr) return false;
    std::fprintf(stderr, "ptztrackd: recording into %s stopped\n", recording_dir.c_str());
    recording_stoppers.emplace_back([r] { r->stop(); });
    return true;
  }

  // RECORD from a client: NAME inside the recordings folder.
  std::string handle_record(const RecordRequest& r) {
    if (!r.enable) return stop_recorder() ? "" : "not recording";
    if (options.record_root.empty()) {
      return "no recordings folder configured (ptztrackd --record-root DIR)";
    }
    std::error_code ec;
    std::filesystem::create_directories(options.record_root, ec);
    if (ec) return options.record_root + ": cannot create the recordings folder: " + ec.message();
    const std::string dir = (std::filesystem::path(options.record_root) / r.name).string();
    try {
      start_recorder(dir);
    } catch (const std::exception& e) {
      return e.what();
    }
    return "";
  }


  void start() {
    if (!config.outputs.token_file.empty()) token = read_token_file(config.outputs.token_file);
    // Before any thread: a socket error is a start-up error, not an exception in the io loop.
    if (!config.outputs.cot_address.empty()) cot_sender.emplace(config.outputs.cot_address);
    if (!options.track_log.empty()) {
      track_log = std::make_unique<std::ofstream>(options.track_log, std::ios::trunc);
      if (!*track_log) throw std::runtime_error(options.track_log + ": cannot open the track log");
    }
    if (!options.record_dir.empty()) start_recorder(options.record_dir);
    notifier.status("configuring devices");
    for (drivers::Axis* a : hardware.axes()) {
      a->configure();
      a->activate();
    }
    hardware.slave.pan->set_mode(kRigAxisModes[2]);
    hardware.slave.tilt->set_mode(kRigAxisModes[3]);
    hardware.master.pan->set_mode(kRigAxisModes[0]);
    hardware.master.tilt->set_mode(kRigAxisModes[1]);
    if (zoom_loop) hardware.slave.zoom->set_mode(drivers::AxisMode::kProfilePosition);
    for (drivers::Camera* c : {hardware.master.camera.get(), hardware.slave.camera.get()}) {
      c->configure();
      c->activate();
    }
    TcpServer::Handler h;
    h.on_open = [this](TcpServer::ConnectionId id) {
      client_server->send(id, to_line(version_message(options.release)));
    };
    h.on_data = [this](TcpServer::ConnectionId id, std::string& input) {
      std::vector<LineSplitter::Line> lines;
      {
        std::lock_guard lock(clients_mutex);
        splitters[id].feed(input, &lines);
      }
      for (const auto& l : lines) handle_request(id, l.text, l.too_long);
      return TcpServer::Action::kKeep;
    };
    h.on_close = [this](TcpServer::ConnectionId id) {
      std::lock_guard lock(clients_mutex);
      splitters.erase(id);
      watching.erase(id);
    };
    client_server = std::make_unique<TcpServer>(config.outputs.client, h);
    client_server->start();
    metrics_server = std::make_unique<MetricsHttpServer>(config.outputs.metrics, metrics);
    metrics_server->start();

    const std::int64_t t = now_ns();
    start_ns = t;
    if (const char* spec = std::getenv("PTZ_TEST_STALL")) {
      std::istringstream list(spec);
      for (std::string item; std::getline(list, item, ',');) {
        char loop[32] = {};
        double at = 0, len = 0;
        if (std::sscanf(item.c_str(), "%31[a-z.]:%lf:%lf", loop, &at, &len) == 3) {
          stalls.push_back({loop, static_cast<std::int64_t>(at * 1e9),
                            static_cast<std::int64_t>(len * 1e9), false});
          std::fprintf(stderr, "ptztrackd: PTZ_TEST_STALL: loop %s stalls %.1f s at %.1f s\n", loop,
                       len, at);
        }
      }
    }
    last_master_frame_ns = t;
    last_slave_frame_ns = t;
    const auto gap = static_cast<std::int64_t>(0.5e9);
    const int s_cap_m = monitor.add("capture.master", gap, t);
    const int s_cap_s = monitor.add("capture.slave", gap, t);
    const int s_vis_m = monitor.add("vision.master", gap, t);
    const int s_vis_s = monitor.add("vision.slave", gap, t);
    const int s_ctl = monitor.add("control", gap, t);
    const int s_io = monitor.add("io", gap, t);
    mode.store(static_cast<int>(Mode::kTracking));
    cv::setNumThreads(options.opencv_threads > 0 ? options.opencv_threads : -1);  // -1: default
    threads.emplace_back([=, this] {
      capture_loop(hardware.master.camera.get(), 0, &master_box, &last_master_frame_ns, s_cap_m);
    });
    threads.emplace_back([=, this] {
      capture_loop(hardware.slave.camera.get(), 1, &slave_box, &last_slave_frame_ns, s_cap_s);
    });
    threads.emplace_back([=, this] { master_vision_loop(s_vis_m); });
    threads.emplace_back([=, this] { slave_vision_loop(s_vis_s); });
    threads.emplace_back([=, this] { control_loop(s_ctl); });
    threads.emplace_back([=, this] { io_loop(s_io); });
    if (const auto period = notifier.watchdog_period()) {
      watchdog = std::make_unique<Watchdog>(notifier, monitor, *period / 2, now_ns,
                                            [this](const std::string& loop) {
                                              fault("loop " + loop + " stalled: watchdog pings stopped");
                                            });
      watchdog->start();
    }
    started_wall = Clock::now();
    started_cpu = cpu_seconds();
    notifier.ready();
    notifier.status("tracking");
  }

  RealtimeSummary run(const std::atomic<bool>& stop_requested) {
    const auto end = options.duration_s > 0
                         ? started_wall + std::chrono::microseconds(static_cast<std::int64_t>(options.duration_s * 1e6))
                         : Clock::time_point::max();
    while (!stop_requested.load() && Clock::now() < end) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    RealtimeSummary summary;
    summary.wall_s = std::chrono::duration<double>(Clock::now() - started_wall).count();
    summary.cpu_s = cpu_seconds() - started_cpu;
    summary.master_frames = master_processed.load();
    summary.slave_frames = slave_processed.load();
    summary.master_dropped = master_box.dropped();
    summary.slave_dropped = slave_box.dropped();
    summary.camera_missing = driver_missing();
    summary.control_cycles = m_cycles->value();
    summary.control_overruns = m_overruns->value();
    summary.setpoints_outside_limits = m_limit_refusals->value();
    summary.drive_recoveries = m_recoveries->value();
    summary.zoom_recoveries = m_zoom_recoveries != nullptr ? m_zoom_recoveries->value() : 0;
    summary.heartbeat_gap_max_ms = heartbeat_gap_max_s() * 1e3;
    {
      std::shared_lock life(pipeline_life);
      summary.ranges_gated = ranges_gated_before.load() + pipeline->ranges_gated();
    }
    std::tie(summary.latency_p50_ms, summary.latency_p99_ms) = latencies.p50_p99();
    std::tie(summary.vision_p50_ms, summary.vision_p99_ms) = vision_times.p50_p99();
    summary.realtime_granted = realtime_granted;
    summary.fps_master = static_cast<double>(summary.master_frames) / summary.wall_s;
    summary.fps_slave = static_cast<double>(summary.slave_frames) / summary.wall_s;
    const std::uint64_t frames = summary.master_frames + summary.slave_frames;
    summary.cpu_ms_per_frame = frames > 0 ? 1e3 * summary.cpu_s / static_cast<double>(frames) : 0.0;
    {
      std::lock_guard lock(faults_mutex);
      summary.faults = all_faults;
    }
    stop_recorder();
    {
      std::lock_guard lock(recordings_mutex);
      for (auto& t : recording_stoppers) t.join();
      recording_stoppers.clear();
      for (const auto& r : recordings) {  // every recording of this run, from --record or RECORD
        const auto st = r->stats();
        summary.recorded_frames += st.frames_written;
        summary.record_dropped_frames += st.frames_dropped;
        summary.recorded_mb += static_cast<double>(st.bytes_written) / 1e6;
        if (!st.error.empty()) std::fprintf(stderr, "ptztrackd: recording: %s\n", st.error.c_str());
      }
    }
    for (const auto* c : {hardware.master.camera.get(), hardware.slave.camera.get()}) {
      const drivers::CameraCounters k = c->counters();
      std::fprintf(stderr,
                   "ptztrackd: camera %s: delivered %llu, completed %llu, failed %llu, incomplete "
                   "%llu, missing frames %llu, dropped by us %llu, reconnects %llu\n",
                   c->name().c_str(), (unsigned long long)k.delivered, (unsigned long long)k.completed,
                   (unsigned long long)k.failed, (unsigned long long)k.incomplete,
                   (unsigned long long)k.missing_frames, (unsigned long long)k.dropped_by_us,
                   (unsigned long long)k.reconnects);
    }
    shutdown();
    return summary;
  }

  void shutdown() {
    notifier.stopping();
    notifier.status("parking");
    // Park: the control thread drives both gimbals to the park position.
    mode.store(static_cast<int>(Mode::kPark));
    const auto park_deadline =
        Clock::now() + std::chrono::milliseconds(static_cast<int>(config.service.park_timeout_s * 1e3));
    constexpr double kParkedRad = 0.002;
    while (Clock::now() < park_deadline && !drive_fault_latched.load()) {
      const bool parked = std::abs(axis_state[0].load() - config.service.park_pan_rad) < kParkedRad &&
                          std::abs(axis_state[1].load() - config.service.park_tilt_rad) < kParkedRad &&
                          std::abs(axis_state[2].load() - config.service.park_pan_rad) < kParkedRad &&
                          std::abs(axis_state[3].load() - config.service.park_tilt_rad) < kParkedRad;
      if (parked) {
        parked_ok = true;
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    if (!parked_ok) std::fprintf(stderr, "ptztrackd: park not reached within %.1f s\n", config.service.park_timeout_s);
    stopping.store(true);
    if (watchdog) watchdog->stop();
    for (auto& t : threads) t.join();
    threads.clear();
    // Bounded by the drives' enable timeouts; a lost drive's tries end on `stopping`.
    if (recovery_thread.joinable()) recovery_thread.join();
    if (zoom_recovery_thread.joinable()) zoom_recovery_thread.join();
    if (client_server) client_server->stop();
    if (metrics_server) metrics_server->stop();
    for (drivers::Camera* c : {hardware.master.camera.get(), hardware.slave.camera.get()}) c->deactivate();
    for (drivers::Axis* a : hardware.axes()) a->deactivate();
  }

  static constexpr int kNoRequest = -1000;

  // PTZ_TEST_STALL=LOOP:AT_S:FOR_S[,...] stalls a loop once per item (fault injection for the
  // watchdog test; LOOP "heartbeat": the master heartbeat, for the drive recovery's tests).
  struct StallInjection {
    std::string loop;
    std::int64_t at_ns = 0, for_ns = 0;
    bool done = false;
  };
  std::vector<StallInjection> stalls;  // read by the control thread only, once started
  std::int64_t start_ns = 0;

  Config config;
  RigHardware hardware;
  PipelineModels models;
  RealtimeOptions options;
  PipelineOptions pipeline_options;
  std::unique_ptr<TrackingPipeline> pipeline;
  // The pipeline object's lifetime: every thread uses it under a shared lock; control replaces it
  // (tracking restarted) under the exclusive lock. Its state has its own locks (daemon/pipeline.hpp).
  std::shared_mutex pipeline_life;
  FrameMailbox master_box, slave_box;
  std::atomic<std::int64_t> last_master_frame_ns{0}, last_slave_frame_ns{0};
  std::atomic<std::uint64_t> master_processed{0}, slave_processed{0};
  std::atomic<std::int64_t> pending_master_received_ns{0};
  LatencyRing latencies;
  LatencyRing vision_times;
  // Master vision -> control: a new estimate to point with (control_loop's frame step).
  std::mutex estimate_mutex;
  std::condition_variable estimate_ready;
  bool new_estimate = false;
  std::atomic<int> mode{static_cast<int>(Mode::kIdle)};
  std::atomic<bool> restart_pipeline{false};
  std::atomic<std::uint64_t> ranges_gated_before{0};  // by pipelines replaced (TRACKING on)
  std::atomic<int> select_request{kNoRequest};
  std::atomic<double> manual_goal_pan{0.0}, manual_goal_tilt{0.0};
  std::atomic<double> slave_setpoint_pan{0.0}, slave_setpoint_tilt{0.0};
  // Zoom loop (config.zoom_loop() and the axis and lens model there): set in the constructor.
  bool zoom_loop = false;
  std::atomic<double> zoom_position{std::numeric_limits<double>::quiet_NaN()};  // counts
  std::atomic<double> zoom_setpoint{std::numeric_limits<double>::quiet_NaN()};
  std::atomic<double> zoom_focal_goal{std::numeric_limits<double>::quiet_NaN()};  // px
  std::atomic<int> zoom_drive{static_cast<int>(drivers::DriveState::kUnknown)};
  std::atomic<double> axis_state[4] = {};
  std::atomic<int> axis_drive[4] = {};
  // The axes the driver gave up when a fault stopped the rig (their state is stale): control's
  // and the recovery's own copy (the recovery runs only while the fault stays latched).
  bool latched_lost[4] = {};
  std::atomic<bool> drive_fault_latched{false}, fault_from_control{false};
  // What io reports of a latched fault and of its recovery: written under latched_mutex by
  // control (the fault) and by recover_drives (the recovery), copied by io after
  // fault_from_control / recovery_from_control (control may latch a new fault before io has read
  // the last one).
  struct LatchedFault {
    int drive[4] = {};
    bool lost[4] = {};
    std::string error[4];
    bool recovering = false;  // the daemon clears this fault itself
  };
  struct RecoveryReport {
    int outcome = kRecoveryIdle;
    std::string error;
    double seconds = 0.0;       // from its start to every axis read back enabled
    bool set_up_again = false;  // a lost axis was configured again (else a fault reset)
  };
  std::mutex latched_mutex;
  LatchedFault latched_for_io;
  RecoveryReport recovery_for_io;
  // Drive recovery (daemon/drive_recovery.hpp): control starts recover_drives() on its thread for a
  // communication fault and, once recovery_state says it ended, joins it and tells io the outcome.
  static constexpr int kRecoveryIdle = 0, kRecoveryRunning = 1, kRecoverySucceeded = 2,
                       kRecoveryFailed = 3;
  static constexpr std::int64_t kRecoveryWindowNs = 3600LL * 1'000'000'000LL;  // per hour
  RecoveryBudget recovery_budget{config.service.max_drive_recoveries_per_hour, kRecoveryWindowNs};
  std::atomic<int> recovery_state{kRecoveryIdle};
  std::thread recovery_thread;
  std::atomic<bool> recovery_from_control{false};
  // The zoom drive's recovery (recover_zoom()): started and joined by control.
  std::atomic<int> zoom_recovery_state{kRecoveryIdle};
  std::thread zoom_recovery_thread;
  std::vector<std::string> recovering_faults;  // io: the messages a recovery clears
  std::atomic<bool> stopping{false};
  std::atomic<bool> realtime_granted{false};
  bool parked_ok = false;

  std::mutex open_mutex;  // guards open, open_has_range, open_serial
  TrackSample open;  // the last slave frame's sample, until its range is final
  bool open_has_range = false;
  std::uint64_t open_serial = 0;
  std::mutex sample_mutex;
  std::condition_variable sample_ready;
  TrackSample latest_sample;
  std::uint64_t sample_seq = 0;

  // I/O thread state.
  core::LocalFrame local_frame;
  Eigen::Vector3d last_position = Eigen::Vector3d::Zero(), velocity = Eigen::Vector3d::Zero();
  std::int64_t last_position_ns = 0;
  std::uint64_t last_position_track = 0;
  bool have_last_position = false, velocity_valid = false;
  double fps_master = 0.0, fps_slave = 0.0;
  std::unique_ptr<std::ofstream> track_log;
  std::optional<CotSender> cot_sender;  // made in start(), used by the io thread only
  // Recordings (--record, RECORD requests): producers use the live one through the atomic;
  // every one made stays alive until the run ends, so a producer never holds a dangling pointer.
  std::atomic<sim::recording::Recorder*> live_recorder{nullptr};
  std::mutex recordings_mutex;  // guards the three below
  std::vector<std::unique_ptr<sim::recording::Recorder>> recordings;
  std::vector<std::thread> recording_stoppers;
  std::string recording_dir;

  std::mutex faults_mutex;
  std::vector<std::string> active_faults, all_faults;

  std::string token;
  std::mutex clients_mutex;
  std::map<TcpServer::ConnectionId, LineSplitter> splitters;
  std::map<TcpServer::ConnectionId, bool> watching;
  std::unique_ptr<TcpServer> client_server;
  MetricsRegistry metrics;
  std::unique_ptr<MetricsHttpServer> metrics_server;
  SdNotifier notifier;
  LoopMonitor monitor;
  std::unique_ptr<Watchdog> watchdog;
  std::vector<std::thread> threads;
  Clock::time_point started_wall;
  double started_cpu = 0.0;

  Histogram* m_latency = nullptr;
  Counter* m_frame_steps = nullptr;
  Counter *m_frames_master = nullptr, *m_frames_slave = nullptr, *m_overruns = nullptr,
          *m_cycles = nullptr, *m_limit_refusals = nullptr, *m_recoveries = nullptr,
          *m_zoom_recoveries = nullptr;
  Gauge *m_drops_master = nullptr, *m_drops_slave = nullptr, *m_fps_master = nullptr,
        *m_fps_slave = nullptr, *m_pointing_error = nullptr, *m_range_sigma = nullptr;
  Gauge* m_drive_state[4] = {};
  Gauge *m_zoom_state = nullptr, *m_zoom_position = nullptr, *m_zoom_focal = nullptr;
  Gauge* m_heartbeat_gap = nullptr;
};

RealtimeDaemon::RealtimeDaemon(Config config, RigHardware hardware, PipelineModels models,
                               RealtimeOptions options)
    : impl_(std::make_unique<Impl>(std::move(config), std::move(hardware), std::move(models),
                                   std::move(options))) {}

RealtimeDaemon::~RealtimeDaemon() {
  if (impl_ && !impl_->threads.empty()) {
    impl_->stopping.store(true);
    for (auto& t : impl_->threads) t.join();
  }
  if (impl_ && impl_->recovery_thread.joinable()) impl_->recovery_thread.join();
  if (impl_ && impl_->zoom_recovery_thread.joinable()) impl_->zoom_recovery_thread.join();
}

void RealtimeDaemon::start() {
  try {
    impl_->start();
  } catch (...) {
    impl_->stopping.store(true);
    for (auto& t : impl_->threads) t.join();
    impl_->threads.clear();
    for (drivers::Axis* a : impl_->hardware.axes()) a->deactivate();
    for (drivers::Camera* c : {impl_->hardware.master.camera.get(), impl_->hardware.slave.camera.get()}) {
      c->deactivate();
    }
    throw;
  }
}

RealtimeSummary RealtimeDaemon::run() { return impl_->run(stop_requested_); }

std::uint16_t RealtimeDaemon::client_port() const {
  return impl_->client_server ? impl_->client_server->port() : 0;
}
std::uint16_t RealtimeDaemon::metrics_port() const {
  return impl_->metrics_server ? impl_->metrics_server->port() : 0;
}

}  // namespace ptz::daemon
