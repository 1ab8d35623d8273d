// GigE Vision camera through Aravis 0.8: the production drivers::Camera backend.
//
// Threads (see docs/cameras.md):
//  - Aravis's stream thread runs our "new-buffer" handler: it pops the finished ArvBuffer, swaps it
//    into a one-slot mailbox (latest frame wins; a frame it overwrites goes straight back to the
//    stream and counts as dropped_by_us) and signals an eventfd. It never blocks, never allocates
//    and never calls a device (GVCP) function.
//  - The consumer (tracking loop) calls take_latest(): it takes the mailbox buffer, copies it into
//    the caller's Frame (reused storage) and gives the buffer back to the stream's pool.
//  - A supervisor thread owned by the camera watches for `control-lost` (flagged by Aravis's
//    heartbeat thread) and for a stream that stopped delivering; it tears the session down, probes
//    and rediscovers the device with exponential backoff, reconfigures it and resumes streaming.
//    Device functions are only ever called from configure()/activate()/deactivate(), the
//    supervisor, and software_trigger(), serialised by one mutex.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "drivers/camera.hpp"

namespace ptz::drivers::aravis {

// Which clock the camera's frame timestamps count in; decides how exposure_mid_ns is estimated.
enum class DeviceClock {
  kHostRealtime,  // synchronised to the host's CLOCK_REALTIME (PTP to this host; Aravis's fake camera)
  kFree,          // free-running camera clock: offset to steady_clock estimated from arrival times
};

// Frames the automatic stream socket buffer holds (socket_buffer_bytes = 0).
inline constexpr long kAutoSocketBufferFrames = 4;

struct AravisCameraOptions {
  std::string name = "camera";  // rig role ("master", "slave"): names every message
  // Which device: the Aravis device id (e.g. "Aravis-Fake-GV01", "Basler-21234567") or its IP
  // address; when empty, the first device whose serial number equals `serial`.
  std::string device_id;
  std::string serial;

  PixelFormat pixel_format = PixelFormat::kMono8;
  // Region of interest in sensor pixels; width/height 0 = the whole sensor from (x, y).
  int region_x = 0, region_y = 0, region_width = 0, region_height = 0;
  double frame_rate_hz = 30.0;  // AcquisitionFrameRate for free run; 0 leaves the camera's value
  double exposure_s = 0.005;    // ExposureTime; 0 leaves the camera's value
  std::optional<double> gain;   // arv_camera_set_gain units: dB on SFNC "Gain", raw on "GainRaw"
  TriggerSettings trigger;

  // GVSP packet size: negotiated with test packets when the camera supports
  // GevSCPSFireTestPacket, otherwise (or when negotiation fails) `packet_size_bytes` is set.
  bool negotiate_packet_size = true;
  int packet_size_bytes = 1500;
  // false: the plain UDP stream socket (the kernel demultiplexes by port). true: Aravis's AF_PACKET
  // ring (needs CAP_NET_RAW), which captures every packet on the host until its filter is attached,
  // so a stream opened while another camera streams can deliver that camera's frame as its own
  // (docs/cameras.md, "Receiver"); the ring also holds a partly filled block up to 5 ms.
  bool packet_socket = false;
  // Stream socket receive buffer (SO_RCVBUF): 0 sizes it to kAutoSocketBufferFrames frames, so a
  // stream thread held off the CPU for a frame time loses nothing; > 0 fixes it.
  int socket_buffer_bytes = 0;
  bool packet_resend = true;
  double packet_timeout_s = 0.02;    // wait for a missing packet before asking for a resend
  double frame_retention_s = 0.1;    // give up on an incomplete frame after this long
  int n_buffers = 8;                 // preallocated frame buffers in the stream pool (>= 3)
  bool deliver_incomplete = true;    // hand frames with missing packets over, marked

  DeviceClock device_clock = DeviceClock::kHostRealtime;
  // SCHED_FIFO priority (1..99) for Aravis's stream thread, set when the thread starts; 0 leaves
  // it. Needs CAP_SYS_NICE (or an RLIMIT_RTPRIO); a failure is a warning, not an error.
  int stream_thread_priority = 0;

  // Supervision. In free run, no frame for stream_timeout_s means a dead stream (0 disables; the
  // trigger modes rely on control-lost only, since frames may legitimately stop there).
  double stream_timeout_s = 1.0;
  double reconnect_initial_backoff_s = 0.1;
  double reconnect_max_backoff_s = 0.5;
  double probe_timeout_s = 0.2;     // unicast GVCP discovery probe of the last known address
  int full_discovery_every = 4;     // every n-th reconnect attempt runs a full Aravis discovery
  double supervisor_period_s = 0.05;
  // Warn when net.core.rmem_max cannot hold the wanted socket buffer.
  std::string rmem_max_path = "/proc/sys/net/core/rmem_max";

  // Throws std::invalid_argument naming "camera.<name>.<key>" and the bad value.
  void check() const;
};

// Reads net.core.rmem_max from `path` and returns a warning with the fix when it is smaller than
// `wanted_bytes` (nullopt when large enough or unreadable).
std::optional<std::string> rmem_max_warning(const std::string& camera_name, long wanted_bytes,
                                            const std::string& path);

// Extends 16-bit GigE Vision 1.x block ids (1..65535, 0 invalid) to a monotonic 64-bit count.
// 64-bit ids (GigE Vision 2 extended ids) pass through. Exposed for tests.
class FrameIdUnwrapper {
 public:
  // Returns the unwrapped id of `raw`; ids must arrive in order (Aravis discards late frames).
  std::uint64_t unwrap(std::uint64_t raw);
  void reset() { have_last_ = false; wraps_ = 0; }

 private:
  bool have_last_ = false;
  std::uint64_t last_raw_ = 0, wraps_ = 0;
};

// Sends one GigE Vision discovery command by unicast to `ip`:3956 and waits for the ack.
bool gvcp_probe(const std::string& ip, double timeout_s);

enum class CameraState { kUnconfigured, kConfigured, kStreaming, kReconnecting };
const char* to_string(CameraState state);

class AravisCamera final : public Camera {
 public:
  explicit AravisCamera(AravisCameraOptions options);  // runs options.check()
  ~AravisCamera() override;
  AravisCamera(const AravisCamera&) = delete;
  AravisCamera& operator=(const AravisCamera&) = delete;

  const std::string& name() const override { return options_.name; }
  // Discovers and opens the device, applies every setting and reads them back. Throws
  // std::runtime_error naming the camera, the device and the reason (bad id lists those found).
  void configure() override;
  // Creates the stream with its buffer pool, starts acquisition and the supervisor.
  void activate() override;
  void deactivate() override;
  CycleResult take_latest(Frame* frame, TimeNs timeout_ns) override;
  CameraCounters counters() const override;
  CycleResult software_trigger() override;

  CameraState state() const { return state_.load(); }
  const AravisCameraOptions& options() const { return options_; }
  // Set after configure(): negotiated or fallback packet size, payload, resolved device.
  int packet_size_bytes() const { return packet_size_.load(); }
  std::string device_id() const;
  std::string device_address() const;
  // Warnings raised so far (rmem_max, packet size fallback), and the last reconnect error.
  std::vector<std::string> warnings() const;
  std::string last_error() const;

  struct Session;  // one opened device + stream; replaced on every reconnect

 private:
  std::shared_ptr<Session> open_session(bool full_discovery);  // throws std::runtime_error
  void start_stream(Session* session);                           // throws std::runtime_error
  void retire_session(std::shared_ptr<Session> session, bool device_alive);
  void supervise();
  bool reconnect_once(int attempt);
  void warn(std::string message);
  std::shared_ptr<Session> current() const;

  AravisCameraOptions options_;
  std::atomic<CameraState> state_{CameraState::kUnconfigured};
  std::atomic<int> packet_size_{0};
  int wake_fd_ = -1;  // eventfd: "a frame is in the mailbox"

  mutable std::mutex session_mutex_;  // guards current_ (held for pointer copies only)
  std::shared_ptr<Session> current_;
  std::mutex device_mutex_;           // serialises device (GVCP) calls between threads

  mutable std::mutex info_mutex_;     // guards the strings below and retired_
  std::string resolved_id_, resolved_address_, last_error_;
  std::vector<std::string> warnings_;
  CameraCounters retired_;            // Aravis statistics of sessions already closed

  std::atomic<std::uint64_t> delivered_{0}, incomplete_{0}, reconnects_{0};
  std::atomic<std::uint64_t> next_frame_id_{0};  // first output id of the next session

  std::thread supervisor_;
  std::mutex supervisor_mutex_;
  std::condition_variable supervisor_cv_;
  bool stop_supervisor_ = false;
  std::vector<std::thread> reapers_;  // tear down dead sessions without holding up reconnection
};

}  // namespace ptz::drivers::aravis
