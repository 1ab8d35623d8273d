// Thread CPU time for the vision stages' profile (CLOCK_THREAD_CPUTIME_ID: on a shared machine
// wall time measures the neighbours as well).
#pragma once

#include <time.h>

#include <cstdint>

namespace ptz::tracking {

inline std::int64_t thread_cpu_ns() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

// Splits the calling thread's CPU time into consecutive stages: lap(&stage) stores the time since
// the previous lap (or construction). Does nothing when off (no clock reads).
class CpuLaps {
 public:
  explicit CpuLaps(bool on) : on_(on), mark_(on ? thread_cpu_ns() : 0) {}
  void lap(std::int64_t* stage) {
    if (!on_) return;
    const std::int64_t now = thread_cpu_ns();
    *stage = now - mark_;
    mark_ = now;
  }

 private:
  bool on_;
  std::int64_t mark_;
};

// Thread CPU time of the stages of one master frame (ns), filled only when profiling is on.
struct DetectorStageCpu {
  std::int64_t input_ns = 0;  // raw frame -> working grey (resize / Bayer greens)
  std::int64_t maps_ns = 0;   // ego-motion maps rebuilt (moving master) or converted to fixed point
  std::int64_t warp_ns = 0;   // working grey -> canvas (remap)
  std::int64_t model_ns = 0;  // gain estimate + per-pixel classification and learning
  std::int64_t labels_ns = 0;   // canvas labels -> image (remap)
  std::int64_t cleanup_ns = 0;  // foreground compare, opening, closing
  std::int64_t blobs_ns = 0;    // connected components, size limits, detections, blob mask
  bool maps_rebuilt = false;    // the master moved since the last frame
};

}  // namespace ptz::tracking
