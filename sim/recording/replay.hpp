// Replay of a `ptztrack-sim --record` recording (docs/recording.md): a loader thread reads the
// records in order a little ahead of the replay clock; the fake cameras and the drive models take
// whatever is due now. Recorded time t maps to replay time start_ns + (t - recording start_ns), so
// frames and encoder samples come out at their recorded timing.
//
// A truncated or damaged recording is replayed up to its last intact record; damage() then says
// where the reader stopped (segment file, byte offset, why) and the last frame of each camera read
// before it.
#pragma once

#include <nlohmann/json.hpp>

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "drivers/lifecycle.hpp"
#include "sim/recording/reader.hpp"
#include "sim/scenario.hpp"

namespace ptz::sim::recording {

using drivers::TimeNs;

// The manifest ptztrack-sim --record writes: the scenario (file name and full TOML text), the
// steady-clock ns of scenario time 0, the cameras (index = record stream) and axes (index = stream).
nlohmann::json sim_manifest(const Scenario& scenario, const std::string& scenario_toml,
                            TimeNs start_ns);

class ReplaySource {
 public:
  // Opens the recording (written by ptztrack-sim --record or ptztrackd --record). Throws
  // std::runtime_error naming the path when it is not one.
  explicit ReplaySource(const std::string& dir);
  ~ReplaySource();
  ReplaySource(const ReplaySource&) = delete;
  ReplaySource& operator=(const ReplaySource&) = delete;

  // "ptztrack-sim" (scenario_toml() is its scenario) or "ptztrackd" (daemon_replay.hpp).
  const std::string& source() const { return source_; }
  const std::string& scenario_toml() const { return scenario_toml_; }
  const std::string& scenario_source() const { return scenario_source_; }
  const nlohmann::json& manifest() const { return reader_.manifest(); }

  // Starts loading; recording scenario time 0 is replayed at steady-clock `start_ns`.
  void start(TimeNs start_ns);
  void stop();

  // Camera i: copies the next recorded frame due at `now` into `out` (width x height; the top-left
  // part when sizes differ) — in order, skipping only frames more than 0.1 s overdue; the previous
  // one again when none is due; before the first is due, the first (pre-roll). False when the
  // camera has no frame loaded at all.
  // `exposure_mid_ns`: the served frame's recorded exposure mid-point on the replay's time line.
  bool fill_frame(size_t camera, std::uint8_t* out, int width, int height, TimeNs now,
                  TimeNs* exposure_mid_ns = nullptr);
  // Axis i: the newest sample due at `now`, its position and velocity interpolated towards the
  // next one when `now` lies between them. False before the first.
  bool axis_sample(size_t axis, TimeNs now, AxisSamplePayload* out);

  // Everything read has been served (the end of the recording, or its damage, is behind `now`).
  bool finished(TimeNs now);
  // Empty when the recording ended cleanly; else where and why the reader stopped, and the last
  // frame of each camera before it, e.g. "seg-000002.ptzrec offset 3149936: truncated record
  // payload (after frame 57 of master, frame 56 of slave)".
  std::string damage() const;
  std::vector<std::uint64_t> frames_served() const;
  std::vector<std::uint64_t> frames_read() const;

 private:
  void read_manifest(const std::string& dir);
  struct Stream {
    std::deque<std::shared_ptr<const Record>> pending;  // read, not yet due
    std::shared_ptr<const Record> current;              // last served
    std::uint64_t read = 0, served = 0;
    std::uint64_t last_frame_id = 0;
  };
  void loader();
  TimeNs replay_time(TimeNs recorded) const {
    return start_ns_.load(std::memory_order_relaxed) + (recorded - rec_start_ns_);
  }

  RecordingReader reader_;
  std::string source_, scenario_toml_, scenario_source_;
  std::vector<std::string> camera_names_;
  TimeNs rec_start_ns_ = 0;
  // Set by start() while the fake cameras may already call fill_frame() (they start first; nothing
  // is loaded before start(), so the value only matters after it).
  std::atomic<TimeNs> start_ns_{0};
  TimeNs last_record_ns_ = 0;  // replay time of the last record read

  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::vector<Stream> cameras_, axes_;
  bool done_ = false;  // the loader has read everything it could
  std::string damage_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

}  // namespace ptz::sim::recording
