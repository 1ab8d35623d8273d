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
#include <mutex>
#include <string>
#include <vector>

#include "drivers/lifecycle.hpp"
#include "sim/rig_sim.hpp"
#include "sim/truth.hpp"

typedef struct _ArvGvFakeCamera ArvGvFakeCamera;
typedef struct _ArvBuffer ArvBuffer;

namespace ptz::sim {

class FakeGvCamera {
 public:
  // `start_ns` is steady_clock ns of scenario time 0. `truth` may be null.
  FakeGvCamera(RigSim& rig, size_t camera_index, drivers::TimeNs start_ns, TruthWriter* truth);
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

  RigSim* rig_;
  size_t index_;
  CameraSpec spec_;
  drivers::TimeNs start_ns_;
  TruthWriter* truth_;
  ArvGvFakeCamera* gv_ = nullptr;
  double packet_loss_ = 0.0;
  std::atomic<std::uint64_t> frames_{0};
  std::vector<std::uint8_t> scratch_;
  std::vector<TargetTruth> truth_targets_;
};

}  // namespace ptz::sim
