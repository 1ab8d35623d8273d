#include "sim/fake_camera.hpp"

#include <arv.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstring>
#include <stdexcept>

namespace ptz::sim {
namespace {

drivers::TimeNs steady_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

constexpr double kUsPerS = 1e6;

}  // namespace

FakeGvCamera::FakeGvCamera(RigSim& rig, size_t camera_index, drivers::TimeNs start_ns,
                           TruthWriter* truth)
    : rig_(&rig),
      index_(camera_index),
      spec_(rig.scenario().cameras.at(camera_index)),
      start_ns_(start_ns),
      truth_(truth) {
  scratch_.resize(static_cast<size_t>(spec_.width) * static_cast<size_t>(spec_.height));
}

FakeGvCamera::FakeGvCamera(const CameraSpec& spec, FrameSource source)
    : source_(std::move(source)), spec_(spec) {}

FakeGvCamera::~FakeGvCamera() { stop(); }

void FakeGvCamera::start() {
  if (gv_) return;
  gv_ = arv_gv_fake_camera_new_full(spec_.address.c_str(), spec_.serial.c_str(), nullptr);
  if (!gv_ || !arv_gv_fake_camera_is_running(gv_)) {
    if (gv_) g_object_unref(gv_);
    gv_ = nullptr;
    throw std::runtime_error("camera " + spec_.name + ": cannot serve GigE Vision on " +
                             spec_.address +
                             " (is the address on lo? run inside tools/netns.sh)");
  }
  ArvFakeCamera* fake = arv_gv_fake_camera_get_fake_camera(gv_);
  // The sensor is the scenario's image: a client asking for the whole sensor gets exactly it.
  arv_fake_camera_write_register(fake, ARV_FAKE_CAMERA_REGISTER_SENSOR_WIDTH,
                                 static_cast<guint32>(spec_.width));
  arv_fake_camera_write_register(fake, ARV_FAKE_CAMERA_REGISTER_SENSOR_HEIGHT,
                                 static_cast<guint32>(spec_.height));
  arv_fake_camera_write_register(fake, ARV_FAKE_CAMERA_REGISTER_WIDTH,
                                 static_cast<guint32>(spec_.width));
  arv_fake_camera_write_register(fake, ARV_FAKE_CAMERA_REGISTER_HEIGHT,
                                 static_cast<guint32>(spec_.height));
  const guint32 format = spec_.pixel_format == drivers::PixelFormat::kMono8
                             ? ARV_PIXEL_FORMAT_MONO_8
                             : ARV_PIXEL_FORMAT_BAYER_RG_8;
  arv_fake_camera_write_register(fake, ARV_FAKE_CAMERA_REGISTER_PIXEL_FORMAT, format);
  arv_fake_camera_write_register(fake, ARV_FAKE_CAMERA_REGISTER_ACQUISITION_FRAME_PERIOD_US,
                                 static_cast<guint32>(kUsPerS / spec_.frame_rate_hz));
  arv_fake_camera_write_register(fake, ARV_FAKE_CAMERA_REGISTER_EXPOSURE_TIME_US,
                                 static_cast<guint32>(spec_.exposure_s * kUsPerS));
  arv_fake_camera_set_fill_pattern(
      fake, reinterpret_cast<ArvFakeCameraFillPattern>(&FakeGvCamera::fill_callback), this);
  if (packet_loss_ > 0.0) set_packet_loss(packet_loss_);
}

void FakeGvCamera::set_packet_loss(double probability) {
  packet_loss_ = std::clamp(probability, 0.0, 1.0);
  if (gv_) g_object_set(gv_, "gvsp-lost-ratio", packet_loss_, nullptr);
}

void FakeGvCamera::stop() {
  if (!gv_) return;
  g_object_unref(gv_);  // joins the fake camera's thread, closes its sockets
  gv_ = nullptr;
}

void FakeGvCamera::fill_callback(ArvBuffer* buffer, void* self, std::uint32_t, std::uint32_t,
                                 std::uint32_t) {
  static_cast<FakeGvCamera*>(self)->fill(buffer);
}

void FakeGvCamera::fill(ArvBuffer* buffer) {
  ArvFakeCamera* fake = arv_gv_fake_camera_get_fake_camera(gv_);
  guint32 width = 0, height = 0;
  arv_fake_camera_read_register(fake, ARV_FAKE_CAMERA_REGISTER_WIDTH, &width);
  arv_fake_camera_read_register(fake, ARV_FAKE_CAMERA_REGISTER_HEIGHT, &height);
  size_t size = 0;
  // Inside the callback the reported size is 0; the buffer holds the full payload (width*height).
  auto* data = static_cast<std::uint8_t*>(const_cast<void*>(arv_buffer_get_data(buffer, &size)));
  if (!data) return;

  const drivers::TimeNs now = steady_ns();
  // GigE Vision timestamps mark the exposure start (what the drivers assume); the exposure being
  // simulated ends now.
  const auto realtime_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                               std::chrono::system_clock::now().time_since_epoch())
                               .count();
  const auto exposure_ns = static_cast<std::int64_t>(spec_.exposure_s * 1e9);
  arv_buffer_set_timestamp(buffer, static_cast<guint64>(realtime_ns - exposure_ns));
  if (source_) {  // replay: the recorded frame, as it was served
    drivers::TimeNs mid = now - exposure_ns / 2;
    const bool have = source_(data, static_cast<int>(width), static_cast<int>(height), &mid);
    // Nothing recorded to show yet (no frame of this camera loaded): a black frame, not whatever
    // the buffer held — the fake camera sends the buffer whatever the callback does.
    if (!have) std::memset(data, 0, static_cast<size_t>(width) * height);
    // Stamped with its recorded exposure (on the replay's time line), not with when it is served.
    arv_buffer_set_timestamp(buffer, static_cast<guint64>(realtime_ns - (now - mid) - exposure_ns / 2));
    if (have) frames_.fetch_add(1);
    return;
  }
  const double t_end = static_cast<double>(now - start_ns_) * 1e-9;
  const double t_mid = t_end - 0.5 * spec_.exposure_s;
  std::vector<JointSample> hist;
  std::array<core::JointAngles, 2> truth_joints{};
  std::optional<double> truth_zoom;
  {
    // Everything read from the rig's joint history is copied here, under its mutex: the drive loop
    // and the other camera step it concurrently (deque push/pop), and an unlocked read there used
    // to crash the simulator (SIGSEGV / SIGBUS in std::deque iterator arithmetic).
    std::lock_guard lock(rig_->mutex());
    rig_->advance_to(t_end);
    hist = rig_->history(spec_.gimbal, t_mid - spec_.exposure_s, t_end);
    if (truth_) truth_joints = sample_gimbal_joints(*rig_, t_mid);
    if (truth_) truth_zoom = sample_slave_zoom(*rig_, t_mid);
  }
  const core::GimbalKinematics& kin = rig_->kinematics(spec_.gimbal);
  const std::uint64_t k = frames_.load();
  CameraRenderer& r = rig_->renderer(index_);
  const bool full = width == static_cast<guint32>(spec_.width) &&
                    height == static_cast<guint32>(spec_.height);
  std::uint8_t* target = full ? data : scratch_.data();
  // A zoom drive: the lens at its position at the exposure mid-point (from the copied history).
  if (rig_->zoom_drive(index_) != nullptr) {
    r.set_zoom(RigSim::interpolate_zoom(hist, t_mid));
  }
  r.render([&](double t) { return kin.world_from_camera(RigSim::interpolate(hist, t)); }, t_mid, k,
           target, &truth_targets_);
  if (!full) {  // the client shrank the image: send the top-left part
    const guint32 w = std::min<guint32>(width, static_cast<guint32>(spec_.width));
    const guint32 h = std::min<guint32>(height, static_cast<guint32>(spec_.height));
    for (guint32 y = 0; y < h; ++y) {
      std::memcpy(data + static_cast<size_t>(y) * width,
                  scratch_.data() + static_cast<size_t>(y) * static_cast<size_t>(spec_.width), w);
    }
  }
  if (truth_) {
    FrameTruthRecord rec;
    rec.camera = spec_.name;
    rec.frame_index = k;
    rec.frame_id = arv_buffer_get_frame_id(buffer);
    rec.t_mid_s = t_mid;
    rec.exposure_mid_ns = now - static_cast<drivers::TimeNs>(0.5 * spec_.exposure_s * 1e9);
    rec.exposure_s = spec_.exposure_s;
    rec.hash = frame_hash(data, static_cast<size_t>(width) * height);
    rec.targets = truth_targets_;
    rec.gimbal_joints = truth_joints;
    rec.slave_zoom = truth_zoom;
    truth_->write_frame(rec, *rig_);
  }
  if (sink_) {
    served_.frame_id = arv_buffer_get_frame_id(buffer);
    served_.width = static_cast<int>(width);
    served_.height = static_cast<int>(height);
    served_.format = spec_.pixel_format;
    served_.status = drivers::FrameStatus::kComplete;
    served_.device_timestamp_ns = static_cast<drivers::TimeNs>(arv_buffer_get_timestamp(buffer));
    served_.exposure_mid_ns = now - static_cast<drivers::TimeNs>(0.5 * spec_.exposure_s * 1e9);
    served_.received_ns = now;
    served_.data.assign(data, data + static_cast<size_t>(width) * height);
    sink_(served_);
  }
  frames_.fetch_add(1);
}

}  // namespace ptz::sim
