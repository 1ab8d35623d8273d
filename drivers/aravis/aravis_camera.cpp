#include "drivers/aravis/aravis_camera.hpp"

#include <arpa/inet.h>
#include <arv.h>
#include <poll.h>
#include <pthread.h>
#include <sched.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <fstream>
#include <stdexcept>
#include <utility>

namespace ptz::drivers::aravis {
namespace {

constexpr double kUsPerS = 1e6;
constexpr TimeNs kNsPerS = 1'000'000'000;
constexpr std::uint64_t kGv1FrameIdPeriod = 65535;  // 16-bit block ids 1..65535 (0 is invalid)
constexpr std::uint64_t kGv1FrameIdMax = 0xFFFF;
constexpr std::uint64_t kHalfGv1Period = 32768;
constexpr int kMinBuffers = 3;
constexpr int kMinPacketSize = 576;     // smallest IPv4 datagram every host must accept
constexpr int kMaxPacketSize = 65000;   // below the 64 KiB UDP limit with headers
constexpr double kFrameRateTolerance = 0.01;  // relative read-back tolerance
constexpr std::size_t kMaxWarnings = 64;
constexpr std::uint16_t kGvcpPort = 3956;
constexpr std::uint8_t kGvcpKey = 0x42;
constexpr std::uint8_t kGvcpFlagAckRequired = 0x01;
constexpr std::uint16_t kGvcpDiscoveryCmd = 0x0002;
constexpr std::uint16_t kGvcpDiscoveryAck = 0x0003;
constexpr std::size_t kGvcpHeaderSize = 8;
constexpr std::size_t kGvcpAckBufferSize = 512;
constexpr auto kRetireWaitStep = std::chrono::milliseconds(1);

TimeNs steady_now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

TimeNs realtime_now_ns() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<TimeNs>(ts.tv_sec) * kNsPerS + ts.tv_nsec;
}

// Aravis's device list is process-global: discovery and opening are serialised across cameras.
std::mutex& discovery_mutex() {
  static std::mutex mutex;
  return mutex;
}

ArvPixelFormat to_arv(PixelFormat format) {
  switch (format) {
    case PixelFormat::kMono8: return ARV_PIXEL_FORMAT_MONO_8;
    case PixelFormat::kBayerRG8: return ARV_PIXEL_FORMAT_BAYER_RG_8;
  }
  return ARV_PIXEL_FORMAT_MONO_8;
}

std::optional<PixelFormat> from_arv(ArvPixelFormat format) {
  if (format == ARV_PIXEL_FORMAT_MONO_8) return PixelFormat::kMono8;
  if (format == ARV_PIXEL_FORMAT_BAYER_RG_8) return PixelFormat::kBayerRG8;
  return std::nullopt;
}

std::string take_error(GError** error) {
  std::string message = (*error != nullptr && (*error)->message != nullptr) ? (*error)->message
                                                                            : "unknown error";
  g_clear_error(error);
  return message;
}

struct BufferMeta {
  TimeNs received_ns = 0;
  std::uint64_t frame_id = 0;
};

}  // namespace

// ---------------------------------------------------------------------------------------------
// Options

void AravisCameraOptions::check() const {
  const std::string where = "camera." + (name.empty() ? std::string("?") : name) + ".";
  auto fail = [&](const std::string& key, const std::string& why) {
    throw std::invalid_argument(where + key + ": " + why);
  };
  if (name.empty()) fail("name", "must not be empty");
  if (device_id.empty() && serial.empty()) fail("device_id", "give device_id or serial");
  if (region_x < 0 || region_y < 0) fail("region", "offsets must be >= 0");
  if (region_width < 0 || region_height < 0) fail("region", "width/height must be >= 0");
  if (!(frame_rate_hz >= 0.0) || !std::isfinite(frame_rate_hz)) fail("frame_rate_hz", "must be >= 0");
  if (!(exposure_s >= 0.0) || !std::isfinite(exposure_s)) fail("exposure_s", "must be >= 0");
  if (frame_rate_hz > 0.0 && exposure_s > 1.0 / frame_rate_hz) {
    fail("exposure_s", "longer than the frame period 1/frame_rate_hz");
  }
  if (gain && !std::isfinite(*gain)) fail("gain", "must be finite");
  if (packet_size_bytes < kMinPacketSize || packet_size_bytes > kMaxPacketSize) {
    fail("packet_size_bytes", "must be in [" + std::to_string(kMinPacketSize) + ", " +
                                  std::to_string(kMaxPacketSize) + "]");
  }
  if (socket_buffer_bytes < 0) fail("socket_buffer_bytes", "must be >= 0 (0 = automatic)");
  if (!(packet_timeout_s > 0.0)) fail("packet_timeout_s", "must be > 0");
  if (!(frame_retention_s >= packet_timeout_s)) fail("frame_retention_s", "must be >= packet_timeout_s");
  if (n_buffers < kMinBuffers) fail("n_buffers", "must be >= " + std::to_string(kMinBuffers));
  if (!(stream_timeout_s >= 0.0)) fail("stream_timeout_s", "must be >= 0 (0 disables)");
  if (frame_rate_hz > 0.0 && stream_timeout_s > 0.0 && stream_timeout_s < 2.0 / frame_rate_hz) {
    fail("stream_timeout_s", "shorter than two frame periods");
  }
  if (!(reconnect_initial_backoff_s > 0.0)) fail("reconnect_initial_backoff_s", "must be > 0");
  if (!(reconnect_max_backoff_s >= reconnect_initial_backoff_s)) {
    fail("reconnect_max_backoff_s", "must be >= reconnect_initial_backoff_s");
  }
  if (!(probe_timeout_s > 0.0)) fail("probe_timeout_s", "must be > 0");
  if (full_discovery_every < 1) fail("full_discovery_every", "must be >= 1");
  if (!(supervisor_period_s > 0.0)) fail("supervisor_period_s", "must be > 0");
  constexpr int kMaxFifoPriority = 99;
  if (stream_thread_priority < 0 || stream_thread_priority > kMaxFifoPriority) {
    fail("stream_thread_priority", "must be in [0, 99] (0 = leave the thread's scheduling)");
  }
  if (trigger.selector.empty()) fail("trigger.selector", "must not be empty");
  if (trigger.mode == TriggerMode::kHardware && trigger.source.empty()) {
    fail("trigger.source", "hardware trigger needs a source line");
  }
}

std::optional<std::string> rmem_max_warning(const std::string& camera_name, long wanted_bytes,
                                            const std::string& path) {
  std::ifstream in(path);
  long rmem_max = 0;
  if (!(in >> rmem_max) || rmem_max >= wanted_bytes) return std::nullopt;
  // The wanted size already holds several frames (kAutoSocketBufferFrames): ask for exactly it.
  const long suggest = wanted_bytes;
  return "camera '" + camera_name + "': net.core.rmem_max is " + std::to_string(rmem_max) +
         " bytes, smaller than the " + std::to_string(wanted_bytes) +
         "-byte stream socket buffer wanted: the kernel will drop stream packets in bursts. Fix: "
         "sysctl -w net.core.rmem_max=" + std::to_string(suggest) +
         " (persist it in /etc/sysctl.d/60-ptztrack.conf)";
}

std::uint64_t FrameIdUnwrapper::unwrap(std::uint64_t raw) {
  if (raw > kGv1FrameIdMax) return raw;  // extended (64-bit) ids never wrap
  if (have_last_ && raw < last_raw_ && last_raw_ - raw > kHalfGv1Period) ++wraps_;
  have_last_ = true;
  last_raw_ = raw;
  return raw + wraps_ * kGv1FrameIdPeriod;
}

bool gvcp_probe(const std::string& ip, double timeout_s) {
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(kGvcpPort);
  if (inet_pton(AF_INET, ip.c_str(), &address.sin_addr) != 1) return false;
  const int fd = socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return false;
  static std::atomic<std::uint16_t> next_id{1};
  std::uint16_t id = next_id.fetch_add(1);
  if (id == 0) id = next_id.fetch_add(1);
  const std::array<std::uint8_t, kGvcpHeaderSize> command = {
      kGvcpKey, kGvcpFlagAckRequired, 0, kGvcpDiscoveryCmd, 0, 0,
      static_cast<std::uint8_t>(id >> 8), static_cast<std::uint8_t>(id & 0xFF)};
  bool ok = false;
  if (sendto(fd, command.data(), command.size(), 0, reinterpret_cast<sockaddr*>(&address),
             sizeof(address)) == static_cast<ssize_t>(command.size())) {
    const TimeNs deadline = steady_now_ns() + static_cast<TimeNs>(timeout_s * kNsPerS);
    std::array<std::uint8_t, kGvcpAckBufferSize> ack{};
    for (TimeNs now = steady_now_ns(); !ok && now < deadline; now = steady_now_ns()) {
      pollfd pfd{fd, POLLIN, 0};
      const int wait_ms = static_cast<int>((deadline - now) / 1'000'000) + 1;
      if (poll(&pfd, 1, wait_ms) <= 0) break;
      const ssize_t n = recv(fd, ack.data(), ack.size(), 0);
      if (n < static_cast<ssize_t>(kGvcpHeaderSize)) continue;
      const std::uint16_t ack_command = static_cast<std::uint16_t>(ack[2] << 8 | ack[3]);
      const std::uint16_t ack_id = static_cast<std::uint16_t>(ack[6] << 8 | ack[7]);
      ok = ack_command == kGvcpDiscoveryAck && ack_id == id;
    }
  }
  close(fd);
  return ok;
}

const char* to_string(CameraState state) {
  switch (state) {
    case CameraState::kUnconfigured: return "unconfigured";
    case CameraState::kConfigured: return "configured";
    case CameraState::kStreaming: return "streaming";
    case CameraState::kReconnecting: return "reconnecting";
  }
  return "invalid";
}

// ---------------------------------------------------------------------------------------------
// Session: one opened device and (once activated) its stream.

struct AravisCamera::Session {
  ArvCamera* camera = nullptr;
  ArvStream* stream = nullptr;
  gulong control_lost_handler = 0;
  gulong new_buffer_handler = 0;
  int width = 0, height = 0;
  std::size_t payload = 0;
  bool deliver_incomplete = true;

  std::atomic<ArvBuffer*> ready{nullptr};  // the mailbox
  std::atomic<bool> control_lost{false};
  std::atomic<TimeNs> last_buffer_ns{0};
  std::atomic<std::uint64_t> dropped{0}, missing_frames{0}, last_output_id{0};
  std::atomic<bool> delivered_any{false};
  int stream_priority = 0;                 // SCHED_FIFO priority asked for the stream thread
  std::atomic<int> priority_errno{0};      // set by the stream thread when that failed
  bool priority_reported = false;          // supervisor-side

  // Stream-thread state.
  std::vector<BufferMeta> meta;  // indexed by the buffer's user data - 1
  FrameIdUnwrapper unwrapper;
  bool have_first = false;
  std::uint64_t first_unwrapped = 0, last_unwrapped = 0, id_base = 0;

  // Consumer-thread state: device clock -> steady clock offset (kFree), a sliding minimum.
  static constexpr std::size_t kOffsetWindow = 32;
  std::array<TimeNs, kOffsetWindow> offsets{};
  std::size_t n_offsets = 0;

  CameraCounters stats() const {
    CameraCounters c;
    if (stream != nullptr) {
      guint64 completed = 0, failures = 0, underruns = 0, resent = 0, missing = 0;
      arv_stream_get_statistics(stream, &completed, &failures, &underruns);
      if (ARV_IS_GV_STREAM(stream)) {
        arv_gv_stream_get_statistics(ARV_GV_STREAM(stream), &resent, &missing);
      }
      c.completed = completed;
      c.failed = failures;
      c.underruns = underruns;
      c.resent_packets = resent;
      c.missing_packets = missing;
    }
    c.dropped_by_us = dropped.load();
    c.missing_frames = missing_frames.load();
    return c;
  }

  // Releases everything; `device_alive` decides whether acquisition is stopped politely (a
  // dead device would make each GVCP command wait for its retries).
  void teardown(bool device_alive) {
    if (stream != nullptr) {
      if (device_alive && camera != nullptr) {
        GError* error = nullptr;
        arv_camera_stop_acquisition(camera, &error);
        g_clear_error(&error);
      }
      arv_stream_set_emit_signals(stream, FALSE);
      if (new_buffer_handler != 0) g_signal_handler_disconnect(stream, new_buffer_handler);
      g_object_unref(stream);  // joins the stream thread, frees the buffers it still holds
      stream = nullptr;
    }
    if (ArvBuffer* buffer = ready.exchange(nullptr)) g_object_unref(buffer);
    if (camera != nullptr) {
      if (control_lost_handler != 0) {
        g_signal_handler_disconnect(arv_camera_get_device(camera), control_lost_handler);
      }
      g_object_unref(camera);
      camera = nullptr;
    }
  }
};

namespace {

void on_control_lost(ArvDevice* /*device*/, gpointer data) {
  static_cast<AravisCamera::Session*>(data)->control_lost.store(true);
}

// Aravis's stream callback: only INIT (on the stream thread, once) is used, to set its priority.
void on_stream_event(void* data, ArvStreamCallbackType type, ArvBuffer* /*buffer*/) {
  auto* s = static_cast<AravisCamera::Session*>(data);
  if (type != ARV_STREAM_CALLBACK_TYPE_INIT || s->stream_priority <= 0) return;
  sched_param param{};
  param.sched_priority = s->stream_priority;
  const int error = pthread_setschedparam(pthread_self(), SCHED_FIFO, &param);
  if (error != 0) s->priority_errno.store(error);
}

}  // namespace

namespace {
// Runs on Aravis's stream thread: swap buffers, count, signal. No device calls, no blocking.
struct StreamHooks {
  static void on_new_buffer(ArvStream* stream, AravisCamera::Session* s, int wake_fd) {
    ArvBuffer* buffer = arv_stream_try_pop_buffer(stream);
    if (buffer == nullptr) return;
    const TimeNs now = steady_now_ns();
    s->last_buffer_ns.store(now);
    const ArvBufferStatus status = arv_buffer_get_status(buffer);
    const bool incomplete =
        status == ARV_BUFFER_STATUS_MISSING_PACKETS || status == ARV_BUFFER_STATUS_TIMEOUT;
    // A failed buffer's frame id is not trustworthy (0 or stale): counting it would look like a
    // 16-bit wrap and count ~65 000 missing frames. Its frame shows up as a gap instead.
    if (status != ARV_BUFFER_STATUS_SUCCESS && !incomplete) {
      arv_stream_push_buffer(stream, buffer);
      return;
    }
    const std::uint64_t raw_id = arv_buffer_get_frame_id(buffer);
    if (raw_id == 0) {  // GigE Vision block id 0 is invalid: no id to count gaps with
      arv_stream_push_buffer(stream, buffer);
      return;
    }
    const std::uint64_t unwrapped = s->unwrapper.unwrap(raw_id);
    if (!s->have_first) {
      s->have_first = true;
      s->first_unwrapped = unwrapped;
    } else if (unwrapped <= s->last_unwrapped) {
      arv_stream_push_buffer(stream, buffer);  // out of order: never hand ids backwards
      return;
    } else if (unwrapped > s->last_unwrapped + 1) {
      s->missing_frames.fetch_add(unwrapped - s->last_unwrapped - 1);
    }
    s->last_unwrapped = unwrapped;

    if (status != ARV_BUFFER_STATUS_SUCCESS && !s->deliver_incomplete) {
      arv_stream_push_buffer(stream, buffer);
      return;
    }
    const auto index = reinterpret_cast<std::uintptr_t>(arv_buffer_get_user_data(buffer));
    const std::uint64_t id = s->id_base + (unwrapped - s->first_unwrapped);
    if (index >= 1 && index <= s->meta.size()) s->meta[index - 1] = {now, id};
    s->last_output_id.store(id);
    s->delivered_any.store(true);
    if (ArvBuffer* old = s->ready.exchange(buffer)) {
      s->dropped.fetch_add(1);
      arv_stream_push_buffer(stream, old);
    }
    const std::uint64_t one = 1;
    [[maybe_unused]] const ssize_t n = write(wake_fd, &one, sizeof(one));
  }
};

struct NewBufferContext {
  AravisCamera::Session* session;
  int wake_fd;
};

void on_new_buffer(ArvStream* stream, gpointer data) {
  auto* context = static_cast<NewBufferContext*>(data);
  StreamHooks::on_new_buffer(stream, context->session, context->wake_fd);
}

void free_context(gpointer data, GClosure* /*closure*/) {
  delete static_cast<NewBufferContext*>(data);
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// AravisCamera

AravisCamera::AravisCamera(AravisCameraOptions options) : options_(std::move(options)) {
  options_.check();
  wake_fd_ = eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
  if (wake_fd_ < 0) {
    throw std::runtime_error("camera '" + options_.name + "': eventfd failed: " +
                             std::strerror(errno));
  }
}

AravisCamera::~AravisCamera() {
  deactivate();
  if (auto s = current()) {
    {
      std::lock_guard<std::mutex> lock(session_mutex_);
      current_.reset();
    }
    s->teardown(true);
  }
  close(wake_fd_);
}

std::shared_ptr<AravisCamera::Session> AravisCamera::current() const {
  std::lock_guard<std::mutex> lock(session_mutex_);
  return current_;
}

void AravisCamera::warn(std::string message) {
  std::fprintf(stderr, "ptztrack: %s\n", message.c_str());
  std::lock_guard<std::mutex> lock(info_mutex_);
  if (warnings_.size() < kMaxWarnings) warnings_.push_back(std::move(message));
}

std::vector<std::string> AravisCamera::warnings() const {
  std::lock_guard<std::mutex> lock(info_mutex_);
  return warnings_;
}

std::string AravisCamera::last_error() const {
  std::lock_guard<std::mutex> lock(info_mutex_);
  return last_error_;
}

std::string AravisCamera::device_id() const {
  std::lock_guard<std::mutex> lock(info_mutex_);
  return resolved_id_;
}

std::string AravisCamera::device_address() const {
  std::lock_guard<std::mutex> lock(info_mutex_);
  return resolved_address_;
}

std::shared_ptr<AravisCamera::Session> AravisCamera::open_session(bool full_discovery) {
  const std::string who = "camera '" + options_.name + "'";
  std::string id, address;
  {
    std::lock_guard<std::mutex> lock(discovery_mutex());
    auto find = [&]() {
      const unsigned n = arv_get_n_devices();
      for (unsigned i = 0; i < n; ++i) {
        const char* dev_id = arv_get_device_id(i);
        const char* dev_address = arv_get_device_address(i);
        const char* dev_serial = arv_get_device_serial_nbr(i);
        const bool match =
            options_.device_id.empty()
                ? (dev_serial != nullptr && options_.serial == dev_serial)
                : ((dev_id != nullptr && options_.device_id == dev_id) ||
                   (dev_address != nullptr && options_.device_id == dev_address));
        if (match && dev_id != nullptr) {
          id = dev_id;
          address = dev_address != nullptr ? dev_address : "";
          return true;
        }
      }
      return false;
    };
    bool found = false;
    if (!full_discovery) found = find();
    if (!found) {
      arv_update_device_list();
      found = find();
    }
    if (!found) {
      std::string seen;
      const unsigned n = arv_get_n_devices();
      for (unsigned i = 0; i < n; ++i) {
        seen += (seen.empty() ? "" : ", ") + std::string(arv_get_device_id(i)) + " at " +
                (arv_get_device_address(i) ? arv_get_device_address(i) : "?") + " serial " +
                (arv_get_device_serial_nbr(i) ? arv_get_device_serial_nbr(i) : "?");
      }
      throw std::runtime_error(
          who + ": no GigE Vision device with " +
          (options_.device_id.empty() ? "serial '" + options_.serial + "'"
                                      : "id or address '" + options_.device_id + "'") +
          " (found: " + (seen.empty() ? std::string("none") : seen) + ")");
    }
  }

  auto session = std::make_shared<Session>();
  session->deliver_incomplete = options_.deliver_incomplete;
  GError* error = nullptr;
  {
    std::lock_guard<std::mutex> lock(discovery_mutex());
    session->camera = arv_camera_new(id.c_str(), &error);
  }
  const std::string where = who + " (" + id + " at " + address + ")";
  if (session->camera == nullptr || error != nullptr) {
    const std::string why = take_error(&error);
    session->teardown(false);
    throw std::runtime_error(where + ": cannot open: " + why);
  }
  {
    std::lock_guard<std::mutex> lock(info_mutex_);
    resolved_id_ = id;
    resolved_address_ = address;
  }
  ArvCamera* cam = session->camera;
  if (!arv_camera_is_gv_device(cam)) {
    session->teardown(false);
    throw std::runtime_error(where + ": not a GigE Vision device");
  }
  session->control_lost_handler = g_signal_connect(arv_camera_get_device(cam), "control-lost",
                                                   G_CALLBACK(on_control_lost), session.get());

  // Every setter goes through here: failure names the feature and value.
  auto expect_ok = [&](const std::string& what) {
    if (error == nullptr) return;
    const std::string why = take_error(&error);
    session->teardown(true);
    throw std::runtime_error(where + ": " + what + ": " + why);
  };
  auto available = [&](const char* feature) {
    const bool yes = arv_camera_is_feature_available(cam, feature, &error);
    g_clear_error(&error);
    return yes;
  };

  arv_camera_set_pixel_format(cam, to_arv(options_.pixel_format), &error);
  expect_ok(std::string("PixelFormat=") + to_string(options_.pixel_format));
  const ArvPixelFormat got_format = arv_camera_get_pixel_format(cam, &error);
  expect_ok("reading PixelFormat");
  if (got_format != to_arv(options_.pixel_format)) {
    session->teardown(true);
    throw std::runtime_error(where + ": PixelFormat reads back as 0x" +
                             std::to_string(got_format) + " after setting " +
                             to_string(options_.pixel_format));
  }

  int sensor_w = 0, sensor_h = 0;
  arv_camera_get_sensor_size(cam, &sensor_w, &sensor_h, &error);
  expect_ok("reading the sensor size");
  const int want_w = options_.region_width > 0 ? options_.region_width : sensor_w - options_.region_x;
  const int want_h =
      options_.region_height > 0 ? options_.region_height : sensor_h - options_.region_y;
  arv_camera_set_region(cam, options_.region_x, options_.region_y, want_w, want_h, &error);
  const std::string region_text = std::to_string(want_w) + "x" + std::to_string(want_h) + "+" +
                                  std::to_string(options_.region_x) + "+" +
                                  std::to_string(options_.region_y);
  expect_ok("region " + region_text);
  int got_x = 0, got_y = 0, got_w = 0, got_h = 0;
  arv_camera_get_region(cam, &got_x, &got_y, &got_w, &got_h, &error);
  expect_ok("reading the region");
  if (got_x != options_.region_x || got_y != options_.region_y || got_w != want_w ||
      got_h != want_h) {
    session->teardown(true);
    throw std::runtime_error(where + ": region " + region_text + " reads back as " +
                             std::to_string(got_w) + "x" + std::to_string(got_h) + "+" +
                             std::to_string(got_x) + "+" + std::to_string(got_y) +
                             " (sensor " + std::to_string(sensor_w) + "x" +
                             std::to_string(sensor_h) + ")");
  }
  session->width = got_w;
  session->height = got_h;

  // Trigger: selector first, then mode/source/activation.
  const TriggerSettings& trigger = options_.trigger;
  const bool has_trigger = available("TriggerMode");
  if (trigger.mode != TriggerMode::kFreeRun && !has_trigger) {
    session->teardown(true);
    throw std::runtime_error(where + ": trigger mode requested but the camera has no TriggerMode");
  }
  if (has_trigger) {
    if (available("TriggerSelector")) {
      arv_camera_set_string(cam, "TriggerSelector", trigger.selector.c_str(), &error);
      expect_ok("TriggerSelector=" + trigger.selector);
    }
    if (trigger.mode == TriggerMode::kFreeRun) {
      arv_camera_set_string(cam, "TriggerMode", "Off", &error);
      expect_ok("TriggerMode=Off");
    } else {
      const std::string source = trigger.mode == TriggerMode::kSoftware ? "Software" : trigger.source;
      arv_camera_set_string(cam, "TriggerSource", source.c_str(), &error);
      expect_ok("TriggerSource=" + source);
      if (trigger.mode == TriggerMode::kHardware && available("TriggerActivation")) {
        arv_camera_set_string(cam, "TriggerActivation", trigger.activation.c_str(), &error);
        expect_ok("TriggerActivation=" + trigger.activation);
      }
      arv_camera_set_string(cam, "TriggerMode", "On", &error);
      expect_ok("TriggerMode=On");
    }
  }

  if (options_.frame_rate_hz > 0.0 && trigger.mode == TriggerMode::kFreeRun) {
    arv_camera_set_frame_rate(cam, options_.frame_rate_hz, &error);
    expect_ok("AcquisitionFrameRate=" + std::to_string(options_.frame_rate_hz));
    const double got = arv_camera_get_frame_rate(cam, &error);
    expect_ok("reading AcquisitionFrameRate");
    if (std::abs(got - options_.frame_rate_hz) > kFrameRateTolerance * options_.frame_rate_hz) {
      warn(where + ": frame rate reads back as " + std::to_string(got) + " Hz, asked " +
           std::to_string(options_.frame_rate_hz) + " Hz");
    }
  }
  if (options_.exposure_s > 0.0) {
    arv_camera_set_exposure_time(cam, options_.exposure_s * kUsPerS, &error);
    expect_ok("ExposureTime=" + std::to_string(options_.exposure_s * kUsPerS) + " us");
  }
  if (options_.gain) {
    arv_camera_set_gain(cam, *options_.gain, &error);
    expect_ok("Gain=" + std::to_string(*options_.gain));
  }

  // Packet size: negotiate with test packets where the camera can fire them, else configured.
  ArvGvDevice* gv_device = ARV_GV_DEVICE(arv_camera_get_device(cam));
  bool negotiated = false;
  if (options_.negotiate_packet_size && available("GevSCPSFireTestPacket")) {
    const guint size = arv_camera_gv_auto_packet_size(cam, &error);
    if (error == nullptr && size > 0) {
      negotiated = true;
    } else {
      warn(where + ": packet size negotiation failed (" + take_error(&error) + "); using " +
           std::to_string(options_.packet_size_bytes) + " bytes");
    }
  }
  if (!negotiated) {
    arv_camera_gv_set_packet_size(cam, options_.packet_size_bytes, &error);
    expect_ok("GevSCPSPacketSize=" + std::to_string(options_.packet_size_bytes));
  }
  const guint packet_size = arv_camera_gv_get_packet_size(cam, &error);
  expect_ok("reading GevSCPSPacketSize");
  packet_size_.store(static_cast<int>(packet_size));
  // The size is decided here; stream creation must not re-test it.
  arv_gv_device_set_packet_size_adjustment(gv_device, ARV_GV_PACKET_SIZE_ADJUSTMENT_NEVER);

  session->payload = arv_camera_get_payload(cam, &error);
  expect_ok("reading PayloadSize");

  const long wanted = options_.socket_buffer_bytes > 0
                          ? options_.socket_buffer_bytes
                          : kAutoSocketBufferFrames * static_cast<long>(session->payload);
  if (auto warning = rmem_max_warning(options_.name, wanted, options_.rmem_max_path)) {
    bool seen = false;
    {
      std::lock_guard<std::mutex> lock(info_mutex_);
      for (const auto& w : warnings_) seen = seen || w == *warning;
    }
    if (!seen) warn(*warning);
  }
  return session;
}

void AravisCamera::start_stream(Session* s) {
  const std::string where = "camera '" + options_.name + "'";
  GError* error = nullptr;
  arv_camera_gv_set_stream_options(s->camera, options_.packet_socket
                                                   ? ARV_GV_STREAM_OPTION_NONE
                                                   : ARV_GV_STREAM_OPTION_PACKET_SOCKET_DISABLED);
  s->stream_priority = options_.stream_thread_priority;
  s->stream = arv_camera_create_stream(s->camera, on_stream_event, s, &error);
  if (s->stream == nullptr || error != nullptr) {
    throw std::runtime_error(where + ": cannot create the stream: " + take_error(&error));
  }
  if (ARV_IS_GV_STREAM(s->stream)) {
    g_object_set(s->stream, "packet-resend",
                 options_.packet_resend ? ARV_GV_STREAM_PACKET_RESEND_ALWAYS
                                        : ARV_GV_STREAM_PACKET_RESEND_NEVER,
                 "packet-timeout", static_cast<guint>(options_.packet_timeout_s * kUsPerS),
                 "frame-retention", static_cast<guint>(options_.frame_retention_s * kUsPerS),
                 nullptr);
    const long bytes = options_.socket_buffer_bytes > 0
                           ? options_.socket_buffer_bytes
                           : kAutoSocketBufferFrames * static_cast<long>(s->payload);
    g_object_set(s->stream, "socket-buffer", ARV_GV_STREAM_SOCKET_BUFFER_FIXED, "socket-buffer-size",
                 static_cast<gint>(std::min<long>(bytes, G_MAXINT)), nullptr);
  }
  s->meta.assign(static_cast<std::size_t>(options_.n_buffers), BufferMeta{});
  for (int i = 0; i < options_.n_buffers; ++i) {
    arv_stream_push_buffer(
        s->stream, arv_buffer_new_full(s->payload, nullptr,
                                       reinterpret_cast<void*>(static_cast<std::uintptr_t>(i + 1)),
                                       nullptr));
  }
  s->id_base = next_frame_id_.load();
  s->new_buffer_handler =
      g_signal_connect_data(s->stream, "new-buffer", G_CALLBACK(on_new_buffer),
                            new NewBufferContext{s, wake_fd_}, free_context, GConnectFlags(0));
  arv_stream_set_emit_signals(s->stream, TRUE);
  s->last_buffer_ns.store(steady_now_ns());
  arv_camera_start_acquisition(s->camera, &error);
  if (error != nullptr) {
    throw std::runtime_error(where + ": AcquisitionStart: " + take_error(&error));
  }
}

void AravisCamera::configure() {
  std::lock_guard<std::mutex> device_lock(device_mutex_);
  if (state_.load() == CameraState::kStreaming || state_.load() == CameraState::kReconnecting) {
    throw std::logic_error("camera '" + options_.name + "': configure() while active");
  }
  if (auto old = current()) {
    {
      std::lock_guard<std::mutex> lock(session_mutex_);
      current_.reset();
    }
    old->teardown(true);
  }
  auto session = open_session(true);
  {
    std::lock_guard<std::mutex> lock(session_mutex_);
    current_ = std::move(session);
  }
  state_.store(CameraState::kConfigured);
}

void AravisCamera::activate() {
  const CameraState state = state_.load();
  if (state == CameraState::kStreaming || state == CameraState::kReconnecting) return;
  if (state == CameraState::kUnconfigured) {
    throw std::logic_error("camera '" + options_.name + "': activate() before configure()");
  }
  {
    std::lock_guard<std::mutex> device_lock(device_mutex_);
    std::shared_ptr<Session> s = current();
    if (!s) {  // deactivated before: open again
      s = open_session(false);
      std::lock_guard<std::mutex> lock(session_mutex_);
      current_ = s;
    }
    try {
      start_stream(s.get());
    } catch (...) {
      {
        std::lock_guard<std::mutex> lock(session_mutex_);
        current_.reset();
      }
      s->teardown(true);
      throw;
    }
  }
  state_.store(CameraState::kStreaming);
  {
    std::lock_guard<std::mutex> lock(supervisor_mutex_);
    stop_supervisor_ = false;
  }
  supervisor_ = std::thread([this] { supervise(); });
}

void AravisCamera::deactivate() {
  if (supervisor_.joinable()) {
    {
      std::lock_guard<std::mutex> lock(supervisor_mutex_);
      stop_supervisor_ = true;
    }
    supervisor_cv_.notify_all();
    supervisor_.join();
  }
  const CameraState state = state_.load();
  if (state == CameraState::kStreaming || state == CameraState::kReconnecting) {
    if (auto s = current()) {
      std::lock_guard<std::mutex> device_lock(device_mutex_);
      const bool alive = !s->control_lost.load();
      retire_session(std::move(s), alive);
    }
    state_.store(CameraState::kConfigured);
  }
  for (auto& reaper : reapers_) reaper.join();
  reapers_.clear();
}

void AravisCamera::retire_session(std::shared_ptr<Session> s, bool device_alive) {
  {
    std::lock_guard<std::mutex> lock(session_mutex_);
    if (current_ == s) current_.reset();
  }
  // Wait for a consumer that is copying a frame out of this session (callers move their reference
  // in, so ours is the last one once it is done).
  while (s.use_count() > 1) std::this_thread::sleep_for(kRetireWaitStep);
  {
    std::lock_guard<std::mutex> lock(info_mutex_);
    const CameraCounters c = s->stats();
    retired_.completed += c.completed;
    retired_.failed += c.failed;
    retired_.underruns += c.underruns;
    retired_.missing_packets += c.missing_packets;
    retired_.resent_packets += c.resent_packets;
    retired_.dropped_by_us += c.dropped_by_us;
    retired_.missing_frames += c.missing_frames;
  }
  if (s->delivered_any.load()) next_frame_id_.store(s->last_output_id.load() + 1);
  if (device_alive) {
    s->teardown(true);
  } else {
    // GVCP commands to a dead device each wait for their retries: do it off the supervisor.
    reapers_.emplace_back([s = std::move(s)] { s->teardown(false); });
  }
}

bool AravisCamera::reconnect_once(int attempt) {
  const std::string address = device_address();
  const bool full = address.empty() || attempt % options_.full_discovery_every == 0;
  if (!full && !gvcp_probe(address, options_.probe_timeout_s)) {
    std::lock_guard<std::mutex> lock(info_mutex_);
    last_error_ = "camera '" + options_.name + "': no GVCP reply from " + address;
    return false;
  }
  std::lock_guard<std::mutex> device_lock(device_mutex_);
  std::shared_ptr<Session> s;
  try {
    s = open_session(full);
    start_stream(s.get());
  } catch (const std::exception& e) {
    if (s) s->teardown(false);
    std::lock_guard<std::mutex> lock(info_mutex_);
    last_error_ = e.what();
    return false;
  }
  std::lock_guard<std::mutex> lock(session_mutex_);
  current_ = std::move(s);
  return true;
}

void AravisCamera::supervise() {
  using Seconds = std::chrono::duration<double>;
  const auto period = Seconds(options_.supervisor_period_s);
  double backoff_s = options_.reconnect_initial_backoff_s;
  int attempt = 0;
  TimeNs lost_at = 0;
  std::unique_lock<std::mutex> lock(supervisor_mutex_);
  while (!stop_supervisor_) {
    const bool reconnecting = state_.load() == CameraState::kReconnecting;
    supervisor_cv_.wait_for(lock, reconnecting ? Seconds(backoff_s) : period);
    if (stop_supervisor_) break;
    lock.unlock();
    if (state_.load() == CameraState::kStreaming) {
      std::shared_ptr<Session> s = current();
      const TimeNs now = steady_now_ns();
      if (s && !s->priority_reported && s->priority_errno.load() != 0) {
        s->priority_reported = true;
        warn("camera '" + options_.name + "': cannot give the stream thread SCHED_FIFO priority " +
             std::to_string(s->stream_priority) + ": " + std::strerror(s->priority_errno.load()) +
             " (needs CAP_SYS_NICE or an rtprio limit)");
      }
      const bool lost = s && s->control_lost.load();
      const bool stalled = s && options_.trigger.mode == TriggerMode::kFreeRun &&
                           options_.stream_timeout_s > 0.0 &&
                           now - s->last_buffer_ns.load() >
                               static_cast<TimeNs>(options_.stream_timeout_s * kNsPerS);
      if (!s || lost || stalled) {
        const std::string address = device_address();
        const bool alive = s && !lost && !address.empty() &&
                           gvcp_probe(address, options_.probe_timeout_s);
        warn("camera '" + options_.name + "': " +
             (lost ? std::string("control-lost") : std::string("no frame for ") +
                                                       std::to_string(options_.stream_timeout_s) +
                                                       " s") +
             (alive ? "; device answers, restarting the stream" : "; reconnecting"));
        state_.store(CameraState::kReconnecting);
        if (s) {
          std::lock_guard<std::mutex> device_lock(device_mutex_);
          retire_session(std::move(s), alive);
        }
        lost_at = now;
        attempt = 0;
        backoff_s = options_.reconnect_initial_backoff_s;
      }
    } else if (state_.load() == CameraState::kReconnecting) {
      ++attempt;
      if (reconnect_once(attempt)) {
        reconnects_.fetch_add(1);
        state_.store(CameraState::kStreaming);
        warn("camera '" + options_.name + "': streaming again after " +
             std::to_string(static_cast<double>(steady_now_ns() - lost_at) / kNsPerS) + " s, " +
             std::to_string(attempt) + " attempt(s)");
        backoff_s = options_.reconnect_initial_backoff_s;
      } else {
        backoff_s = std::min(2.0 * backoff_s, options_.reconnect_max_backoff_s);
      }
    }
    lock.lock();
  }
}

CycleResult AravisCamera::take_latest(Frame* frame, TimeNs timeout_ns) {
  if (frame == nullptr) return CycleResult::fail("camera '" + options_.name + "': null frame");
  const TimeNs deadline = steady_now_ns() + timeout_ns;
  for (;;) {
    if (std::shared_ptr<Session> s = current()) {
      if (ArvBuffer* buffer = s->ready.exchange(nullptr)) {
        const auto index = reinterpret_cast<std::uintptr_t>(arv_buffer_get_user_data(buffer));
        const BufferMeta meta =
            (index >= 1 && index <= s->meta.size()) ? s->meta[index - 1] : BufferMeta{};
        // An incomplete frame may have lost its leader packet, which describes the image (the
        // image getters then complain): use the geometry read back at configuration.
        const ArvBufferStatus status = arv_buffer_get_status(buffer);
        const bool described = status == ARV_BUFFER_STATUS_SUCCESS;
        const int w = described ? arv_buffer_get_image_width(buffer) : s->width;
        const int h = described ? arv_buffer_get_image_height(buffer) : s->height;
        std::size_t size = 0;
        const auto* data = static_cast<const std::uint8_t*>(arv_buffer_get_data(buffer, &size));
        const std::size_t n = static_cast<std::size_t>(std::max(w, 0)) * std::max(h, 0);
        frame->data.resize(n);  // keeps capacity: no allocation once sized
        const std::size_t copy = std::min(n, size);
        if (data != nullptr && copy > 0) std::memcpy(frame->data.data(), data, copy);
        if (copy < n) std::memset(frame->data.data() + copy, 0, n - copy);
        frame->frame_id = meta.frame_id;
        frame->width = w;
        frame->height = h;
        frame->format = described ? from_arv(arv_buffer_get_image_pixel_format(buffer))
                                        .value_or(options_.pixel_format)
                                  : options_.pixel_format;
        frame->status = status == ARV_BUFFER_STATUS_SUCCESS ? FrameStatus::kComplete
                                                            : FrameStatus::kMissingPackets;
        frame->device_timestamp_ns = static_cast<TimeNs>(arv_buffer_get_timestamp(buffer));
        frame->received_ns = meta.received_ns;
        // Device timestamp -> steady clock; the timestamp is taken as the exposure start.
        TimeNs offset = 0;
        if (options_.device_clock == DeviceClock::kHostRealtime) {
          offset = steady_now_ns() - realtime_now_ns();
        } else {
          s->offsets[s->n_offsets % Session::kOffsetWindow] =
              meta.received_ns - frame->device_timestamp_ns;
          ++s->n_offsets;
          const std::size_t n_valid = std::min(s->n_offsets, Session::kOffsetWindow);
          offset = *std::min_element(s->offsets.begin(), s->offsets.begin() + n_valid);
        }
        frame->exposure_mid_ns = frame->device_timestamp_ns + offset +
                                 static_cast<TimeNs>(options_.exposure_s * kNsPerS / 2.0);
        arv_stream_push_buffer(s->stream, buffer);
        delivered_.fetch_add(1);
        if (frame->status != FrameStatus::kComplete) incomplete_.fetch_add(1);
        return CycleResult::ok();
      }
    }
    const TimeNs now = steady_now_ns();
    if (now >= deadline) {
      return CycleResult::fail("camera '" + options_.name + "': no frame within " +
                               std::to_string(timeout_ns / 1'000'000) + " ms (" +
                               to_string(state_.load()) + ")");
    }
    const TimeNs remaining = deadline - now;
    timespec wait{static_cast<time_t>(remaining / kNsPerS), static_cast<long>(remaining % kNsPerS)};
    pollfd pfd{wake_fd_, POLLIN, 0};
    ppoll(&pfd, 1, &wait, nullptr);
    std::uint64_t drained = 0;
    [[maybe_unused]] const ssize_t n = read(wake_fd_, &drained, sizeof(drained));
  }
}

CameraCounters AravisCamera::counters() const {
  CameraCounters c;
  {
    std::lock_guard<std::mutex> lock(info_mutex_);
    c = retired_;
  }
  if (std::shared_ptr<Session> s = current()) {
    const CameraCounters live = s->stats();
    c.completed += live.completed;
    c.failed += live.failed;
    c.underruns += live.underruns;
    c.missing_packets += live.missing_packets;
    c.resent_packets += live.resent_packets;
    c.dropped_by_us += live.dropped_by_us;
    c.missing_frames += live.missing_frames;
  }
  c.delivered = delivered_.load();
  c.incomplete = incomplete_.load();
  c.reconnects = reconnects_.load();
  return c;
}

CycleResult AravisCamera::software_trigger() {
  if (options_.trigger.mode != TriggerMode::kSoftware) {
    return CycleResult::fail("camera '" + options_.name + "': not in software trigger mode");
  }
  std::unique_lock<std::mutex> device_lock(device_mutex_, std::try_to_lock);
  if (!device_lock.owns_lock()) {
    return CycleResult::fail("camera '" + options_.name + "': device busy (reconnecting)");
  }
  std::shared_ptr<Session> s = current();
  if (!s || state_.load() != CameraState::kStreaming) {
    return CycleResult::fail("camera '" + options_.name + "': not streaming");
  }
  GError* error = nullptr;
  arv_camera_software_trigger(s->camera, &error);
  if (error != nullptr) {
    return CycleResult::fail("camera '" + options_.name + "': TriggerSoftware: " +
                             take_error(&error));
  }
  return CycleResult::ok();
}

}  // namespace ptz::drivers::aravis
