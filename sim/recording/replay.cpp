#include "sim/recording/replay.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <stdexcept>

namespace ptz::sim::recording {

namespace {

constexpr TimeNs kLookaheadNs = 300'000'000;  // read this far ahead of the replay clock
constexpr TimeNs kLoaderPollNs = 5'000'000;
constexpr TimeNs kFirstFrameLookaheadNs = 10'000'000'000;
constexpr TimeNs kMaxLateNs = 100'000'000;  // a frame this late is skipped, not served
// Encoder samples are interpolated only across gaps and steps this small (not across a pause in
// the recording, nor across a wrap of the angle).
constexpr TimeNs kMaxInterpolationGapNs = 50'000'000;
constexpr double kMaxInterpolationStepRad = 0.5;

TimeNs steady_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

}  // namespace

nlohmann::json sim_manifest(const Scenario& s, const std::string& scenario_toml, TimeNs start_ns) {
  nlohmann::json m;
  m["source"] = "ptztrack-sim";
  m["scenario_file"] = s.source;
  m["scenario_toml"] = scenario_toml;
  m["start_ns"] = start_ns;
  m["cameras"] = nlohmann::json::array();
  for (const auto& c : s.cameras) {
    m["cameras"].push_back({{"name", c.name},
                            {"serial", c.serial},
                            {"address", c.address},
                            {"width", c.width},
                            {"height", c.height},
                            {"pixel_format", drivers::to_string(c.pixel_format)},
                            {"frame_rate_hz", c.frame_rate_hz},
                            {"exposure_s", c.exposure_s}});
  }
  m["axes"] = nlohmann::json::array();
  for (const auto& d : s.drives) {
    nlohmann::json a = {{"name", d.name},
                        {"protocol", to_string(d.protocol)},
                        {"gimbal", to_string(d.gimbal)},
                        {"joint", to_string(d.joint)},
                        {"unit", "rad (encoder)"}};
    if (d.protocol == DriveProtocol::kCanopen) a["node_id"] = d.node_id;
    else a["unit_id"] = d.unit_id;
    m["axes"].push_back(a);
  }
  m["text_streams"] = {{"1", "ground truth (docs/simulator.md#truth-file)"}, {"2", "events"}};
  return m;
}

ReplaySource::ReplaySource(const std::string& dir) : reader_(dir) {
  try {
    read_manifest(dir);
  } catch (const nlohmann::json::exception& e) {
    // A key of the wrong type (json's own message names neither file nor key): name the file.
    throw std::runtime_error(dir + "/manifest.json: " + e.what());
  }
}

void ReplaySource::read_manifest(const std::string& dir) {
  const auto& m = reader_.manifest();
  const auto start = m.find("start_ns");
  source_ = m.value("source", "");
  if (start == m.end() || !start->is_number_integer()) {
    throw std::runtime_error(dir + "/manifest.json: no \"start_ns\" (not a recording)");
  }
  if (source_ == "ptztrack-sim") {
    const auto toml = m.find("scenario_toml");
    if (toml == m.end() || !toml->is_string()) {
      throw std::runtime_error(dir + "/manifest.json: a ptztrack-sim recording without its "
                               "\"scenario_toml\"");
    }
    scenario_toml_ = toml->get<std::string>();
    scenario_source_ = m.value("scenario_file", dir + "/manifest.json");
  } else if (source_ == "ptztrackd") {
    scenario_source_ = m.value("config_file", dir + "/manifest.json");
  } else {
    throw std::runtime_error(dir + "/manifest.json: \"source\" is \"" + source_ +
                             "\", expected \"ptztrack-sim\" or \"ptztrackd\"");
  }
  rec_start_ns_ = start->get<TimeNs>();
  for (const auto& c : m.value("cameras", nlohmann::json::array())) {
    camera_names_.push_back(c.value("name", "camera"));
  }
  cameras_.resize(camera_names_.size());
  axes_.resize(m.value("axes", nlohmann::json::array()).size());
}

ReplaySource::~ReplaySource() { stop(); }

void ReplaySource::start(TimeNs start_ns) {
  start_ns_.store(start_ns);
  thread_ = std::thread([this] { loader(); });
}

void ReplaySource::stop() {
  stop_.store(true);
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void ReplaySource::loader() {
  for (;;) {
    if (stop_.load()) return;
    // Read ahead only as far as the lookahead: memory stays bounded for long recordings.
    {
      std::unique_lock lock(mutex_);
      // ... but always far enough to hold each camera's first frame (served until it is due).
      bool first_frames = true;
      for (const auto& c : cameras_) first_frames = first_frames && c.read > 0;
      const TimeNs ahead = first_frames ? kLookaheadNs : kFirstFrameLookaheadNs;
      if (last_record_ns_ > steady_ns() + ahead) {
        wake_.wait_for(lock, std::chrono::nanoseconds(kLoaderPollNs));
        continue;
      }
    }
    auto record = std::make_shared<Record>();
    if (!reader_.next(record.get())) {
      std::lock_guard lock(mutex_);
      done_ = true;
      if (!reader_.stop_reason().empty()) {
        std::string last;
        for (size_t i = 0; i < cameras_.size(); ++i) {
          last += (i ? ", " : "") + std::string("frame ") +
                  (cameras_[i].read ? std::to_string(cameras_[i].read - 1) : std::string("none")) +
                  " of " + camera_names_[i];
        }
        damage_ = reader_.stop_reason() + " (after " + last + ")";
      }
      return;
    }
    const TimeNs t = replay_time(record->header.time_ns);
    std::lock_guard lock(mutex_);
    last_record_ns_ = std::max(last_record_ns_, t);
    const size_t stream = record->header.stream;
    if (record->type() == RecordType::kFrame && record->frame() && stream < cameras_.size()) {
      cameras_[stream].pending.push_back(std::move(record));
      ++cameras_[stream].read;
    } else if (record->type() == RecordType::kAxisSample && record->axis() &&
               stream < axes_.size()) {
      axes_[stream].pending.push_back(std::move(record));
      ++axes_[stream].read;
    }
    // Text records (truth, events) are not served: the recorded truth stays in the recording.
  }
}

bool ReplaySource::fill_frame(size_t camera, std::uint8_t* out, int width, int height, TimeNs now,
                              TimeNs* exposure_mid_ns) {
  std::shared_ptr<const Record> r;
  {
    std::lock_guard lock(mutex_);
    if (camera >= cameras_.size()) return false;
    Stream& s = cameras_[camera];
    // One recorded frame per served frame, in order (the fake camera runs at the recorded rate);
    // frames already kMaxLateNs overdue are skipped so a stall does not delay the rest.
    bool fresh = false;
    while (!s.pending.empty() && replay_time(s.pending.front()->header.time_ns) <= now) {
      s.current = std::move(s.pending.front());
      s.pending.pop_front();
      fresh = true;
      if (s.pending.empty() || now - replay_time(s.pending.front()->header.time_ns) < kMaxLateNs) {
        break;
      }
    }
    if (fresh) ++s.served;
    // Before its first recorded frame is due the camera shows that frame (pre-roll): every frame
    // served is a recorded one.
    r = s.current ? s.current : s.pending.empty() ? nullptr : s.pending.front();
    if (!r) return false;
  }
  if (exposure_mid_ns != nullptr) *exposure_mid_ns = replay_time(r->header.time_ns);
  const FramePayload& f = *r->frame();
  const std::uint8_t* px = r->pixels();
  const int fw = static_cast<int>(f.width), fh = static_cast<int>(f.height);
  if (fw == width && fh == height) {
    std::memcpy(out, px, static_cast<size_t>(fw) * static_cast<size_t>(fh));
  } else {  // the client's region differs from the recording: the top-left part
    const int w = std::min(fw, width), h = std::min(fh, height);
    for (int y = 0; y < h; ++y) {
      std::memcpy(out + static_cast<size_t>(y) * static_cast<size_t>(width),
                  px + static_cast<size_t>(y) * static_cast<size_t>(fw), static_cast<size_t>(w));
    }
  }
  return true;
}

bool ReplaySource::axis_sample(size_t axis, TimeNs now, AxisSamplePayload* out) {
  std::lock_guard lock(mutex_);
  if (axis >= axes_.size()) return false;
  Stream& s = axes_[axis];
  while (!s.pending.empty() && replay_time(s.pending.front()->header.time_ns) <= now) {
    s.current = std::move(s.pending.front());
    s.pending.pop_front();
    ++s.served;
  }
  if (!s.current) return false;
  *out = *s.current->axis();
  // Between two samples: the position at `now`, interpolated. Held, a 250 Hz recording would lag
  // up to a sample period (4 mrad at 1 rad/s), on top of the replaying daemon's own bus delay.
  if (!s.pending.empty()) {
    const AxisSamplePayload& next = *s.pending.front()->axis();
    const TimeNs t0 = replay_time(s.current->header.time_ns);
    const TimeNs t1 = replay_time(s.pending.front()->header.time_ns);
    if (t1 > t0 && t1 - t0 <= kMaxInterpolationGapNs &&
        std::abs(next.position_rad - out->position_rad) < kMaxInterpolationStepRad) {
      const double f = static_cast<double>(now - t0) / static_cast<double>(t1 - t0);
      out->position_rad += f * (next.position_rad - out->position_rad);
      out->velocity_rad_s += f * (next.velocity_rad_s - out->velocity_rad_s);
    }
  }
  return true;
}

bool ReplaySource::finished(TimeNs now) {
  std::lock_guard lock(mutex_);
  return done_ && now >= last_record_ns_;
}

std::string ReplaySource::damage() const {
  std::lock_guard lock(mutex_);
  return damage_;
}

std::vector<std::uint64_t> ReplaySource::frames_served() const {
  std::lock_guard lock(mutex_);
  std::vector<std::uint64_t> v;
  for (const auto& s : cameras_) v.push_back(s.served);
  return v;
}

std::vector<std::uint64_t> ReplaySource::frames_read() const {
  std::lock_guard lock(mutex_);
  std::vector<std::uint64_t> v;
  for (const auto& s : cameras_) v.push_back(s.read);
  return v;
}

}  // namespace ptz::sim::recording
