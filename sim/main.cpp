// ptztrack-sim: the simulated rig. Serves the scenario's cameras as GigE Vision devices (Aravis fake
// cameras on their own loopback addresses) and steps the drive models in real time, writing ground
// truth; or, with --virtual, renders the scenario on a virtual clock as fast as it can.
// See docs/simulator.md.
#include <arv.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <iostream>
#include <memory>
#include <optional>
#include <string>
#include <thread>

#include <sys/resource.h>

#include <opencv2/core/utility.hpp>

#include "sim/canopen/canopen_rig.hpp"
#include "sim/fake_camera.hpp"
#include "sim/gv_client.hpp"
#include "sim/inprocess.hpp"
#include "sim/modbus/modbus_rig.hpp"
#include "sim/recording/recorder.hpp"
#include "sim/recording/daemon_replay.hpp"
#include "sim/recording/replay.hpp"
#include "sim/rig_sim.hpp"
#include "sim/scenario.hpp"
#include "sim/truth.hpp"

namespace {

using namespace ptz::sim;

constexpr int kExitUsage = 64;     // EX_USAGE
constexpr int kExitScenario = 65;  // EX_DATAERR: bad scenario
constexpr int kExitNoInput = 66;   // EX_NOINPUT: --replay DIR is not a recording
constexpr int kExitRuntime = 70;   // EX_SOFTWARE: failed while running
constexpr double kDriveStepPeriodS = 0.001;
constexpr double kDriveTruthPeriodS = 0.01;

std::atomic<bool> g_stop{false};
void on_signal(int) { g_stop = true; }

struct Args {
  std::string scenario;
  std::optional<double> duration_s;
  bool virtual_clock = false;
  std::string truth;
  bool masks = false;
  std::string pull;  // comma-separated device ids: client mode
  double pull_seconds = 3.0;
  int packet_size = 8000;
  canopen::CanopenRigOptions can_hub;  // --can-hub HOST:PORT
  bool can_hub_given = false;
  std::string record;  // --record DIR
  std::string replay;  // --replay DIR
};

double process_cpu_s() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

void usage(std::FILE* to) {
  std::fprintf(to,
               "usage: ptztrack-sim --scenario FILE [--duration S] [--virtual] [--truth FILE] "
               "[--masks]\n"
               "  --scenario FILE  TOML scenario (docs/scenario.md)\n"
               "  --duration S     override the scenario's duration (seconds)\n"
               "  --virtual        in-process virtual clock, faster than real time, repeatable\n"
               "  --truth FILE     write JSON-lines ground truth (docs/simulator.md)\n"
               "  --masks          include target masks (row runs) in the truth file\n"
               "  --can-hub H:P    CANopen UDP hub address (default 127.0.0.1:11898)\n"
               "  --record DIR     record the run (frames, drive samples, truth, scenario;\n"
               "                   docs/recording.md); real time only\n"
               "       ptztrack-sim --replay DIR [--duration S] [--can-hub H:P]\n"
               "  serve a recording: its frames on the fake cameras, its encoder samples on the\n"
               "  CANopen and Modbus drives, at recorded timing; commands are logged, not obeyed.\n"
               "  A ptztrackd recording is served on the devices of its recorded configuration\n"
               "  (the CAN hub from its udp: interface unless --can-hub is given)\n"
               "       ptztrack-sim --pull ID[,ID...] [--seconds S] [--packet-size BYTES]\n"
               "  client mode: stream from GigE Vision devices, print frame counts as JSON\n"
               "Real-time mode serves each camera on its own loopback address: run it under\n"
               "tools/netns.sh (a private network namespace with 127.0.0.2.. on lo).\n");
}

std::optional<Args> parse_args(int argc, char** argv) {
  Args a;
  for (int i = 1; i < argc; ++i) {
    const std::string k = argv[i];
    auto value = [&]() -> std::optional<std::string> {
      if (i + 1 >= argc) return std::nullopt;
      return std::string(argv[++i]);
    };
    if (k == "--scenario") {
      auto v = value();
      if (!v) return std::nullopt;
      a.scenario = *v;
    } else if (k == "--duration") {
      auto v = value();
      if (!v) return std::nullopt;
      char* end = nullptr;
      const double d = std::strtod(v->c_str(), &end);
      if (end == v->c_str() || *end != '\0' || !(d > 0.0)) {
        std::fprintf(stderr, "ptztrack-sim: --duration: expected seconds > 0, got \"%s\"\n",
                     v->c_str());
        return std::nullopt;
      }
      a.duration_s = d;
    } else if (k == "--virtual") {
      a.virtual_clock = true;
    } else if (k == "--truth") {
      auto v = value();
      if (!v) return std::nullopt;
      a.truth = *v;
    } else if (k == "--pull") {
      auto v = value();
      if (!v) return std::nullopt;
      a.pull = *v;
    } else if (k == "--seconds" || k == "--packet-size") {
      auto v = value();
      if (!v) return std::nullopt;
      char* end = nullptr;
      const double d = std::strtod(v->c_str(), &end);
      if (end == v->c_str() || *end != '\0' || !(d > 0.0)) {
        std::fprintf(stderr, "ptztrack-sim: %s: expected a number > 0\n", k.c_str());
        return std::nullopt;
      }
      if (k == "--seconds") a.pull_seconds = d;
      else a.packet_size = static_cast<int>(d);
    } else if (k == "--can-hub") {
      auto v = value();
      if (!v) return std::nullopt;
      try {
        a.can_hub = canopen::parse_hub_address(*v);
        a.can_hub_given = true;
      } catch (const std::invalid_argument& e) {
        std::fprintf(stderr, "ptztrack-sim: --can-hub: %s\n", e.what());
        return std::nullopt;
      }
    } else if (k == "--record" || k == "--replay") {
      auto v = value();
      if (!v || v->empty()) return std::nullopt;
      (k == "--record" ? a.record : a.replay) = *v;
    } else if (k == "--masks") {
      a.masks = true;
    } else if (k == "--help" || k == "-h") {
      usage(stdout);
      std::exit(0);
    } else {
      std::fprintf(stderr, "ptztrack-sim: unknown option %s\n", k.c_str());
      return std::nullopt;
    }
  }
  if (a.scenario.empty() && a.pull.empty() && a.replay.empty()) return std::nullopt;
  if (!a.replay.empty() && (!a.scenario.empty() || !a.record.empty() || a.virtual_clock)) {
    std::fprintf(stderr, "ptztrack-sim: --replay takes its scenario from the recording; it does "
                         "not combine with --scenario, --record or --virtual\n");
    return std::nullopt;
  }
  if (!a.record.empty() && a.virtual_clock) {
    std::fprintf(stderr, "ptztrack-sim: --record records a real-time run; drop --virtual\n");
    return std::nullopt;
  }
  return a;
}

double now_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

int run_virtual_mode(RigSim& rig, double duration, TruthWriter* truth) {
  VirtualRunOptions o;
  o.duration_s = duration;
  o.truth = truth;
  const double wall0 = now_s();
  const VirtualRunResult r = run_virtual(rig, o);
  const double wall = now_s() - wall0;
  std::printf(
      "{\"mode\":\"virtual\",\"frames\":%llu,\"sim_s\":%.3f,\"wall_s\":%.3f,\"speedup\":%.2f,"
      "\"combined_hash\":\"%016llx\"}\n",
      static_cast<unsigned long long>(r.frames), duration, wall, duration / wall,
      static_cast<unsigned long long>(r.combined_hash));
  return 0;
}

ptz::drivers::TimeNs steady_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

// --record DIR: the recorder, fed by the fake cameras (frames as served), the drive loop (every
// 1 ms sample) and a tail of the truth file (its lines become ground-truth text records).
class RecordSession {
 public:
  RecordSession(const std::string& dir, const Scenario& s, const std::string& toml,
                ptz::drivers::TimeNs start_ns, const std::string& truth_path)
      : start_ns_(start_ns), truth_path_(truth_path),
        rec_(options(dir), recording::sim_manifest(s, toml, start_ns)) {}
  recording::Recorder& recorder() { return rec_; }
  void event(double t_s, const std::string& what) {
    rec_.record_text(recording::TextStream::kEvent, at(t_s),
                     "{\"type\":\"event\",\"t_s\":" + std::to_string(t_s) + ",\"what\":\"" + what +
                         "\"}");
  }
  // New complete lines of the (flushed) truth file -> text records, stamped with their t_s.
  void pump_truth() {
    if (!in_.is_open()) in_.open(truth_path_, std::ios::binary);
    if (!in_) return;
    in_.clear();
    in_.seekg(static_cast<std::streamoff>(offset_));
    std::string chunk((std::istreambuf_iterator<char>(in_)), std::istreambuf_iterator<char>());
    size_t pos = 0;
    for (size_t nl; (nl = chunk.find('\n', pos)) != std::string::npos; pos = nl + 1) {
      const std::string line = chunk.substr(pos, nl - pos);
      double t = 0.0;
      const size_t k = line.find("\"t_s\":");
      if (k != std::string::npos) t = std::strtod(line.c_str() + k + 6, nullptr);
      rec_.record_text(recording::TextStream::kTruth, at(t), line);
    }
    offset_ += pos;
  }
  void finish() {
    pump_truth();
    rec_.stop();
  }

 private:
  static recording::RecorderOptions options(const std::string& dir) {
    recording::RecorderOptions o;
    o.dir = dir;
    return o;
  }
  ptz::drivers::TimeNs at(double t_s) const {
    return start_ns_ + static_cast<ptz::drivers::TimeNs>(t_s * 1e9);
  }
  ptz::drivers::TimeNs start_ns_;
  std::string truth_path_;
  recording::Recorder rec_;
  std::ifstream in_;
  std::uint64_t offset_ = 0;
};

ptz::drivers::DriveState drive_state_of(const DriveDynamics& d) {
  using ptz::drivers::DriveState;
  if (d.fault() != DriveFault::kNone) return DriveState::kFault;
  if (d.quick_stopping()) return DriveState::kQuickStop;
  return d.enabled() ? DriveState::kEnabled : DriveState::kDisabled;
}

int run_real_time(RigSim& rig, double duration, TruthWriter* truth, const Args& args,
                  const std::string& scenario_toml) {
  const Scenario& s = rig.scenario();
  const auto start = std::chrono::steady_clock::now();
  const ptz::drivers::TimeNs start_ns =
      std::chrono::duration_cast<std::chrono::nanoseconds>(start.time_since_epoch()).count();
  std::unique_ptr<RecordSession> rec;
  if (!args.record.empty()) {
    rec = std::make_unique<RecordSession>(args.record, s, scenario_toml, start_ns,
                                          args.truth.empty() ? args.record + "/truth.jsonl"
                                                             : args.truth);
    std::fprintf(stderr, "ptztrack-sim: recording to %s\n", args.record.c_str());
  }
  std::vector<std::unique_ptr<FakeGvCamera>> cams;
  for (size_t i = 0; i < s.cameras.size(); ++i) {
    cams.push_back(std::make_unique<FakeGvCamera>(rig, i, start_ns, truth));
    if (rec) {
      cams.back()->set_frame_sink([r = &rec->recorder(), i](const ptz::drivers::Frame& f) {
        r->record_frame(static_cast<std::uint16_t>(i), f);
      });
    }
    cams.back()->start();
    std::fprintf(stderr, "ptztrack-sim: camera %s (%s, %dx%d %s @ %.1f Hz) on %s\n",
                 s.cameras[i].name.c_str(), s.cameras[i].serial.c_str(), s.cameras[i].width,
                 s.cameras[i].height, ptz::drivers::to_string(s.cameras[i].pixel_format),
                 s.cameras[i].frame_rate_hz, s.cameras[i].address.c_str());
  }
  // The drives on the wire: CiA 402 slaves behind a UDP CAN hub, Modbus drives on their servers.
  // Both move RigSim's drive models under rig.mutex(): the motion the protocols command is the
  // motion the cameras render and the truth file records.
  canopen::CanopenRig can(rig, args.can_hub);
  can.start();
  modbus::ModbusRig mb(rig);
  mb.start();
  for (const auto& line : can.describe()) std::fprintf(stderr, "ptztrack-sim: drive %s\n", line.c_str());
  for (const auto& line : mb.describe()) std::fprintf(stderr, "ptztrack-sim: drive %s\n", line.c_str());
  // Statistics window: from the moment every camera is streaming (a client started acquisition)
  // to the end, so that the CPU share reflects rendering + serving, not waiting for a client.
  double cpu0 = 0.0;
  std::optional<std::chrono::steady_clock::time_point> window_start;
  std::vector<std::uint64_t> frames0(cams.size(), 0);
  size_t next_fault = 0;
  struct Restore {
    double at_s;
    std::string event;        // truth event when it ends
    std::function<void()> undo;
  };
  std::vector<Restore> restore;  // faults with a duration, to end
  double next_truth = 0.0;
  std::uint64_t truth_ticks = 0;
  auto next_tick = start;
  while (!g_stop) {
    next_tick += std::chrono::microseconds(static_cast<int>(kDriveStepPeriodS * 1e6));
    std::this_thread::sleep_until(next_tick);
    const double t = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (t >= duration) break;
    if (!window_start) {
      bool all = true;
      for (auto& c : cams) all = all && c->frames() > 0;
      if (all) {
        window_start = std::chrono::steady_clock::now();
        cpu0 = process_cpu_s();
        for (size_t i = 0; i < cams.size(); ++i) frames0[i] = cams[i]->frames();
      }
    }
    {
      std::lock_guard lock(rig.mutex());
      rig.advance_to(t);
      if (rec) {  // every drive sample, stamped with its measurement time
        const auto at = start_ns + static_cast<ptz::drivers::TimeNs>(rig.time() * 1e9);
        for (size_t i = 0; i < s.drives.size(); ++i) {
          const DriveDynamics* dd = rig.drive(s.drives[i].name);
          ptz::drivers::AxisState st;
          st.position_rad = dd->measured_position_rad();
          st.velocity_rad_s = dd->velocity_rad_s();
          st.measured_at_ns = at;
          st.drive_state = drive_state_of(*dd);
          rec->recorder().record_axis(static_cast<std::uint16_t>(i), st);
        }
      }
      if (truth && t >= next_truth) {
        for (const auto& d : s.drives) {
          const DriveDynamics* dd = rig.drive(d.name);
          truth->write_drive(d.name, rig.time(), dd->true_position_rad(),
                             dd->measured_position_rad(), dd->velocity_rad_s());
        }
        next_truth += kDriveTruthPeriodS;
        if (rec && ++truth_ticks % 10 == 0) {  // every 0.1 s: truth lines into the recording
          truth->flush();
          rec->pump_truth();
        }
      }
    }
    while (next_fault < s.faults.size() && s.faults[next_fault].at_s <= t) {
      const FaultSpec& f = s.faults[next_fault++];
      std::fprintf(stderr, "ptztrack-sim: t=%.2f fault %s on %s\n", t, to_string(f.kind),
                   f.device.c_str());
      if (truth) truth->write_event(t, std::string(to_string(f.kind)) + " " + f.device);
      if (rec) rec->event(t, std::string(to_string(f.kind)) + " " + f.device);
      const double until = f.duration_s > 0.0 ? t + f.duration_s : duration + 1.0;
      bool applied = true;
      switch (f.kind) {
        case FaultKind::kCameraLost: {
          const auto i = static_cast<size_t>(rig.camera_index(f.device));
          cams[i]->stop();
          restore.push_back({until, "camera_back " + f.device, [&cams, i] { cams[i]->start(); }});
          break;
        }
        case FaultKind::kPacketDrop: {
          const auto i = static_cast<size_t>(rig.camera_index(f.device));
          cams[i]->set_packet_loss(f.probability);
          restore.push_back({until, "packet_drop_end " + f.device,
                             [&cams, i] { cams[i]->set_packet_loss(0.0); }});
          break;
        }
        case FaultKind::kHeartbeatLoss:
        case FaultKind::kDriveReboot:
          applied = can.apply_fault(f, t);  // ended by can.tick()
          break;
        case FaultKind::kModbusTimeout:
          applied = mb.apply_fault(f);  // the server ends the silence itself
          if (applied) restore.push_back({t + f.duration_s, "modbus_back " + f.device, [] {}});
          break;
        case FaultKind::kDriveFault:
        case FaultKind::kEmergency:
          // Latched in the drive model and reported by its protocol (EMCY / alarm register).
          applied = can.apply_fault(f, t) || mb.apply_fault(f);
          break;
      }
      if (!applied) {
        std::fprintf(stderr, "ptztrack-sim: fault %s on %s: no such device served in this mode\n",
                     to_string(f.kind), f.device.c_str());
      }
    }
    for (const auto& event : can.tick(t)) {
      if (truth) truth->write_event(t, event);
      if (rec) rec->event(t, event);
    }
    for (auto it = restore.begin(); it != restore.end();) {
      if (it->at_s <= t) {
        it->undo();
        if (truth) truth->write_event(t, it->event);
        if (rec) rec->event(t, it->event);
        it = restore.erase(it);
      } else {
        ++it;
      }
    }
  }
  const auto end = std::chrono::steady_clock::now();
  const double cpu = window_start ? process_cpu_s() - cpu0 : 0.0;
  const double wall = std::chrono::duration<double>(end - start).count();
  const double window = window_start ? std::chrono::duration<double>(end - *window_start).count() : 0.0;
  std::string frames, window_frames;
  for (size_t i = 0; i < cams.size(); ++i) {
    frames += (i ? ",\"" : "\"") + s.cameras[i].name + "\":" + std::to_string(cams[i]->frames());
    window_frames += (i ? ",\"" : "\"") + s.cameras[i].name +
                     "\":" + std::to_string(cams[i]->frames() - frames0[i]);
  }
  for (auto& c : cams) c->stop();
  std::string recorded;
  if (rec) {
    if (truth) truth->flush();
    rec->finish();
    const auto st = rec->recorder().stats();
    recorded = ",\"recorded\":{\"frames\":" + std::to_string(st.frames_written) +
               ",\"frames_dropped\":" + std::to_string(st.frames_dropped) +
               ",\"bytes\":" + std::to_string(st.bytes_written) + "}";
    if (!st.error.empty()) {
      std::fprintf(stderr, "ptztrack-sim: recording %s: %s\n", args.record.c_str(), st.error.c_str());
    }
  }
  // window_*: while every camera streamed (see above); cpu_s is process CPU time in that window.
  std::printf("{\"mode\":\"real_time\",\"wall_s\":%.3f,\"frames\":{%s},\"window_s\":%.3f,"
              "\"cpu_s\":%.3f,\"window_frames\":{%s}%s}\n",
              wall, frames.c_str(), window, cpu, window_frames.c_str(), recorded.c_str());
  return 0;
}

// --replay DIR: the recording's frames on the same fake cameras, its encoder samples on the same
// CANopen / Modbus drives (the drive models in replay mode), at recorded timing.
int run_replay(const Args& args) {
  std::unique_ptr<recording::ReplaySource> src;
  try {
    src = std::make_unique<recording::ReplaySource>(args.replay);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "ptztrack-sim: --replay: %s\n", e.what());
    return kExitNoInput;
  }
  std::optional<Scenario> sc;
  std::vector<double> axis_scale;  // per drive: model units per recorded unit (ptztrackd: zoom counts)
  canopen::CanopenRigOptions can_hub = args.can_hub;
  if (src->source() == "ptztrackd") {
    // A rig recording: its devices come from the daemon's configuration in the manifest.
    try {
      recording::DaemonReplayRig r =
          recording::daemon_replay_rig(src->manifest(), args.replay + "/manifest.json");
      sc = std::move(r.scenario);
      axis_scale = std::move(r.axis_scale);
      if (r.can_hub && !args.can_hub_given) can_hub = *r.can_hub;
      for (const auto& n : r.notes) std::fprintf(stderr, "ptztrack-sim: replay: %s\n", n.c_str());
    } catch (const std::exception& e) {
      std::fprintf(stderr, "ptztrack-sim: --replay %s\n", e.what());
      return kExitScenario;
    }
  } else {
    try {
      sc = parse_scenario(src->scenario_toml(), src->scenario_source());
    } catch (const ScenarioError& e) {
      std::fprintf(stderr, "ptztrack-sim: --replay %s: recorded scenario: %s\n",
                   args.replay.c_str(), e.what());
      return kExitScenario;
    }
  }
  const auto& m = src->manifest();
  if (m.value("cameras", nlohmann::json::array()).size() != sc->cameras.size() ||
      m.value("axes", nlohmann::json::array()).size() != sc->drives.size()) {
    std::fprintf(stderr, "ptztrack-sim: --replay %s/manifest.json: cameras/axes do not match the "
                         "recorded scenario\n", args.replay.c_str());
    return kExitNoInput;
  }
  RigSim rig(*sc, RigSim::DrivesOnly{});
  for (const auto& d : sc->drives) rig.drive(d.name)->set_replay(true);
  std::vector<std::unique_ptr<FakeGvCamera>> cams;
  for (size_t i = 0; i < sc->cameras.size(); ++i) {
    const CameraSpec& c = sc->cameras[i];
    cams.push_back(std::make_unique<FakeGvCamera>(
        c, [r = src.get(), i](std::uint8_t* out, int w, int h, ptz::drivers::TimeNs* mid) {
          return r->fill_frame(i, out, w, h, steady_ns(), mid);
        }));
    cams.back()->start();
    std::fprintf(stderr, "ptztrack-sim: replay camera %s (%s, %dx%d %s @ %.1f Hz) on %s\n",
                 c.name.c_str(), c.serial.c_str(), c.width, c.height,
                 ptz::drivers::to_string(c.pixel_format), c.frame_rate_hz, c.address.c_str());
  }
  canopen::CanopenRig can(rig, can_hub);
  can.start();
  modbus::ModbusRig mb(rig);
  mb.start();
  for (const auto& line : can.describe()) std::fprintf(stderr, "ptztrack-sim: drive %s\n", line.c_str());
  for (const auto& line : mb.describe()) std::fprintf(stderr, "ptztrack-sim: drive %s\n", line.c_str());
  const auto start = std::chrono::steady_clock::now();
  const ptz::drivers::TimeNs start_ns = steady_ns();
  src->start(start_ns);
  std::fprintf(stderr, "ptztrack-sim: replaying %s (recorded from %s)\n", args.replay.c_str(),
               src->scenario_source().c_str());
  std::vector<std::uint64_t> seen(sc->drives.size(), 0);
  std::vector<double> logged_at(sc->drives.size(), -1e9);
  auto next_tick = start;
  while (!g_stop) {
    next_tick += std::chrono::microseconds(static_cast<int>(kDriveStepPeriodS * 1e6));
    std::this_thread::sleep_until(next_tick);
    const ptz::drivers::TimeNs now = steady_ns();
    const double t = static_cast<double>(now - start_ns) * 1e-9;
    if (args.duration_s && t >= *args.duration_s) break;
    std::vector<std::string> log;
    {
      std::lock_guard lock(rig.mutex());
      for (size_t i = 0; i < sc->drives.size(); ++i) {
        DriveDynamics* dd = rig.drive(sc->drives[i].name);
        recording::AxisSamplePayload p;
        if (src->axis_sample(i, now, &p)) {
          const double scale = i < axis_scale.size() ? axis_scale[i] : 1.0;  // zoom: counts
          dd->replay_sample(p.position_rad * scale, p.velocity_rad_s * scale);
        }
        // Commands are accepted and logged (at most once a second per drive), not obeyed.
        if (dd->commands() != seen[i] && t - logged_at[i] >= 1.0) {
          char line[256];
          std::snprintf(line, sizeof line,
                        "ptztrack-sim: replay t=%.2f: %s got %llu command(s), last set-point "
                        "%.6f rad (not obeyed: replaying)",
                        t, sc->drives[i].name.c_str(),
                        static_cast<unsigned long long>(dd->commands() - seen[i]),
                        dd->last_command_rad());
          log.emplace_back(line);
          seen[i] = dd->commands();
          logged_at[i] = t;
        }
      }
      rig.advance_to(t);
    }
    for (const auto& l : log) std::fprintf(stderr, "%s\n", l.c_str());
    if (src->finished(now)) break;
  }
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  for (auto& c : cams) c->stop();
  mb.stop();
  can.stop();
  src->stop();
  const auto served = src->frames_served();
  const auto read = src->frames_read();
  std::string frames_read, frames_served;
  for (size_t i = 0; i < sc->cameras.size(); ++i) {
    frames_read += (i ? ",\"" : "\"") + sc->cameras[i].name + "\":" + std::to_string(read[i]);
    frames_served += (i ? ",\"" : "\"") + sc->cameras[i].name + "\":" + std::to_string(served[i]);
  }
  const std::string damage = src->damage();
  std::printf("{\"mode\":\"replay\",\"wall_s\":%.3f,\"frames_read\":{%s},\"frames_served\":{%s},"
              "\"complete\":%s}\n",
              wall, frames_read.c_str(), frames_served.c_str(), damage.empty() ? "true" : "false");
  if (!damage.empty()) {
    std::fprintf(stderr, "ptztrack-sim: replay stopped at the damage: %s/%s\n", args.replay.c_str(),
                 damage.c_str());
    return kExitScenario;  // EX_DATAERR: replayed up to the damage
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const auto args = parse_args(argc, argv);
  if (!args) {
    usage(stderr);
    return kExitUsage;
  }
  if (!args->pull.empty()) {
    std::vector<std::string> ids;
    size_t pos = 0;
    while (pos <= args->pull.size()) {
      const size_t comma = args->pull.find(',', pos);
      const size_t end = comma == std::string::npos ? args->pull.size() : comma;
      if (end > pos) ids.push_back(args->pull.substr(pos, end - pos));
      pos = end + 1;
    }
    const auto streams = pull_frames(ids, args->pull_seconds, args->packet_size);
    bool ok = true;
    for (const auto& st : streams) {
      std::printf("{\"device\":\"%s\",\"opened\":%s,\"width\":%d,\"height\":%d,"
                  "\"pixel_format\":\"%s\",\"frames\":%llu,\"failed\":%llu,\"mean_level\":%.1f,"
                  "\"error\":\"%s\"}\n",
                  st.device_id.c_str(), st.opened ? "true" : "false", st.width, st.height,
                  st.pixel_format.c_str(), static_cast<unsigned long long>(st.frames),
                  static_cast<unsigned long long>(st.failed), st.mean_level, st.error.c_str());
      ok = ok && st.opened && st.frames > 0;
    }
    return ok ? 0 : kExitRuntime;
  }
  if (!args->replay.empty()) {
    std::signal(SIGINT, on_signal);
    std::signal(SIGTERM, on_signal);
    try {
      return run_replay(*args);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "ptztrack-sim: replay: %s\n", e.what());
      return kExitRuntime;
    }
  }
  std::optional<Scenario> scenario;
  std::string scenario_toml;
  try {
    scenario = load_scenario(args->scenario);
    std::ifstream in(args->scenario, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    scenario_toml = ss.str();
  } catch (const ScenarioError& e) {
    std::fprintf(stderr, "ptztrack-sim: bad scenario: %s\n", e.what());
    return kExitScenario;
  }
  const double duration = args->duration_s.value_or(scenario->duration_s);
  std::string truth_path = args->truth;
  if (!args->record.empty()) {
    // Refuse before anything is written into the folder (the truth file goes there by default).
    std::error_code ec;
    if (std::filesystem::exists(std::filesystem::path(args->record) / "manifest.json")) {
      std::fprintf(stderr, "ptztrack-sim: --record %s: already holds a recording\n",
                   args->record.c_str());
      return kExitUsage;
    }
    std::filesystem::create_directories(args->record, ec);
    if (ec) {
      std::fprintf(stderr, "ptztrack-sim: --record %s: cannot create: %s\n", args->record.c_str(),
                   ec.message().c_str());
      return kExitRuntime;
    }
    if (truth_path.empty()) truth_path = args->record + "/truth.jsonl";
  }
  // One OpenCV thread per caller: the fake cameras render on their own threads, and OpenCV's
  // spinning worker pool would only burn the CPU the daemon needs.
  cv::setNumThreads(1);
  try {
    RenderOptions ro;
    ro.masks = args->masks;
    RigSim rig(*scenario, ro);
    std::unique_ptr<TruthWriter> truth;
    if (!truth_path.empty()) truth = std::make_unique<TruthWriter>(truth_path, rig.scenario());
    std::signal(SIGINT, on_signal);
    std::signal(SIGTERM, on_signal);
    const int rc = args->virtual_clock ? run_virtual_mode(rig, duration, truth.get())
                                       : run_real_time(rig, duration, truth.get(), *args,
                                                       scenario_toml);
    if (truth) truth->flush();
    return rc;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "ptztrack-sim: %s\n", e.what());
    return kExitRuntime;
  }
}
