// One simulated camera on the wire: an Aravis ArvGvFakeCamera (real GVCP control channel and GVSP
// stream) bound to the camera's own loopback address, whose fill-pattern callback renders the
// scene from the gimbal's pose over the exposure that just ended.
//
// Timing: the fake camera's thread calls the fill callback once per frame period (register
// AcquisitionFramePeriod, set from frame_rate_hz). The exposure is taken to end at that instant,
// so its mid-point is now - exposure_s / 2 (steady_clock), and the frame is rendered from the joint
// history around that time. The render runs without the rig's mutex (on a copy of the history).
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <mutex>
#include <string>
#include <vector>

#include "drivers/camera.hpp"
#include "drivers/lifecycle.hpp"
#include "sim/rig_sim.hpp"
#include "sim/truth.hpp"

typedef struct _ArvGvFakeCamera ArvGvFakeCamera;
typedef struct _ArvBuffer ArvBuffer;

namespace ptz::sim {

class FakeGvCamera {
 public:
  // Replay: fills `out` (width x height bytes, the size the client asked for, `width` per row) with
  // the frame to serve now and sets `exposure_mid_ns` (steady clock) to when it was exposed on the
  // replay's time line, so its GigE timestamp says so; false when there is none (a black frame is
  // sent then).
  using FrameSource = std::function<bool(std::uint8_t* out, int width, int height,
                                         drivers::TimeNs* exposure_mid_ns)>;
  // Recording: every frame exactly as served (pixels, id, exposure mid-point, receive time).
  using FrameSink = std::function<void(const drivers::Frame&)>;

  // `start_ns` is steady_clock ns of scenario time 0. `truth` may be null.
  FakeGvCamera(RigSim& rig, size_t camera_index, drivers::TimeNs start_ns, TruthWriter* truth);
  // Serves recorded frames (ptztrack-sim --replay) with the camera's address, serial, size, format
  // and frame rate; nothing is rendered.
  FakeGvCamera(const CameraSpec& spec, FrameSource source);
  // Before start(): hand every served frame to `sink` (called on the fake camera's thread).
  void set_frame_sink(FrameSink sink) { sink_ = std::move(sink); }
  ~FakeGvCamera();
  FakeGvCamera(const FakeGvCamera&) = delete;
  FakeGvCamera& operator=(const FakeGvCamera&) = delete;

  // Starts serving; throws std::runtime_error naming the camera and address when the fake camera
  // cannot bind (address not configured on lo: run under tools/netns.sh).
  void start();
  void stop();  // the device disappears from the network (fault camera_lost); safe to repeat
  bool running() const { return gv_ != nullptr; }
  // Fault packet_drop: each GVSP packet is dropped with this probability (0 <= p <= 1; Aravis's
  // "gvsp-lost-ratio"); kept across stop()/start().
  void set_packet_loss(double probability);
  std::uint64_t frames() const { return frames_.load(); }
  const CameraSpec& spec() const { return spec_; }

 private:
  static void fill_callback(ArvBuffer* buffer, void* self, std::uint32_t exposure_us,
                            std::uint32_t gain, std::uint32_t pixel_format);
  void fill(ArvBuffer* buffer);

  RigSim* rig_ = nullptr;  // null when replaying
  FrameSource source_;
  FrameSink sink_;
  drivers::Frame served_;  // what the sink gets (reused)
  size_t index_ = 0;
  CameraSpec spec_;
  drivers::TimeNs start_ns_ = 0;
  TruthWriter* truth_ = nullptr;
  ArvGvFakeCamera* gv_ = nullptr;
  double packet_loss_ = 0.0;
  std::atomic<std::uint64_t> frames_{0};
  std::vector<std::uint8_t> scratch_;
  std::vector<TargetTruth> truth_targets_;
};

}  // namespace ptz::sim
