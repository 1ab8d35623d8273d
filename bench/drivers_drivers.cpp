// Suite "drivers": the drivers' real-protocol figures in one JSON object.
//
// Cameras (measured here): two fake GigE Vision cameras (Aravis ArvGvFakeCamera, real GVCP/GVSP
// over loopback) at 127.0.0.1 ("master") and 127.0.0.2 ("slave"), 1024x1024 Mono8 at 30 fps, read
// by two drivers::aravis::AravisCamera with one consumer thread each that waits in take_latest().
// The frames are rendered by the simulator's sim::CameraRenderer (default scenario) when the sim
// module is built (PTZ_BENCH_HAVE_SIM), otherwise by a cheap moving square; the JSON says which.
//
// Latency: device timestamp -> the consumer holding the frame. Aravis's fake camera stamps frames
// with g_get_real_time() (CLOCK_REALTIME, microsecond resolution) just before its fill callback;
// the callback copies the newest image the renderer thread finished (the simulator renders each
// camera on its own thread, up to 30 fps, at normal priority: on the rig the camera is separate
// hardware) and re-stamps the frame (arv_buffer_set_timestamp) as the end of the simulated
// exposure/readout. The latency is then the camera->consumer delivery (GVSP packetisation,
// loopback, Aravis's stream thread, our mailbox and copy), not the renderer's cost, which is
// reported apart (render_ms_*, images_rendered: when the renderer cannot keep up, a camera re-sends
// its newest image). Latency = CLOCK_REALTIME at the consumer - timestamp.
//
// Drop fraction: 1 - complete frames delivered / frames the camera sent between the first and the
// last frame delivered (ids are contiguous; missing ids, incomplete frames and frames overwritten
// in the mailbox all count as dropped).
//
// Two fake cameras need two addresses and must not meet other processes' GVCP ports: the camera
// part runs in a forked child inside a private user + network namespace (tests/support/netns.hpp;
// what `unshare -rn` does), with lo up and 127.0.0.2 added. The CANopen and Modbus parts come from
// the suites "drivers.canopen" and "drivers.modbus" when they are registered, and are merged in.
#include <arv.h>
#include <poll.h>
#include <pthread.h>
#include <sched.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "bench/bench.hpp"
#include "drivers/aravis/aravis_camera.hpp"
#include "tests/support/netns.hpp"

#ifdef PTZ_BENCH_HAVE_SIM
#include "sim/render.hpp"
#include "sim/scenario.hpp"
#include "sim/world.hpp"
#endif

namespace {

using ptz::drivers::CameraCounters;
using ptz::drivers::CycleResult;
using ptz::drivers::Frame;
using ptz::drivers::FrameStatus;
using ptz::drivers::TimeNs;
using ptz::drivers::aravis::AravisCamera;
using ptz::drivers::aravis::AravisCameraOptions;

constexpr int kWidth = 1024, kHeight = 1024;
constexpr double kFps = 30.0;
constexpr double kExposureS = 0.005;
constexpr double kSecondsFull = 60.0, kSecondsQuick = 5.0;
constexpr double kWarmupS = 1.0;  // frames of the first second are not measured
constexpr int kPacketSize = 8192;  // what jumbo frames give on the rig; loopback carries it
constexpr TimeNs kTakeTimeoutNs = 200'000'000;
// The receiving side runs as the daemon would on the rig (systemd CPUSchedulingPolicy=fifo): the
// stream threads and the consumers SCHED_FIFO 10; the simulated cameras' send threads (which only
// copy the newest rendered image and packetise it) SCHED_FIFO 5; the renderers normal priority.
// All need CAP_SYS_NICE (root: the namespace is then a plain network namespace); without
// it they keep normal scheduling and the JSON says so.
constexpr int kReceivePriority = 10;
constexpr int kCameraPriority = 5;  // the fake cameras' send threads (copy + GVSP), below ours
constexpr double kNsPerMs = 1e6;
constexpr double kNoDropFloor = 1e-6;  // plotted instead of 0 on the log axis
constexpr std::uint8_t kBackground = 32, kForeground = 200;
constexpr int kSquare = 64, kStepPx = 8;

TimeNs realtime_ns() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<TimeNs>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

// The clock of Frame::received_ns (std::chrono::steady_clock, as the driver stamps it).
TimeNs steady_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const double rank = p * static_cast<double>(v.size() - 1);
  const auto lo = static_cast<std::size_t>(std::floor(rank));
  const std::size_t hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (rank - static_cast<double>(lo)) * (v[hi] - v[lo]);
}

// One fake camera and what it needs to draw frames.
struct BenchCamera {
  std::string name, address, serial;
  int index = 0;
  ArvGvFakeCamera* gv = nullptr;
  std::atomic<std::uint64_t> rendered{0};
  std::mutex render_mutex;  // guards render_ms (the fill thread appends, the main thread reads)
  std::vector<double> render_ms;
#ifdef PTZ_BENCH_HAVE_SIM
  std::unique_ptr<ptz::sim::CameraRenderer> renderer;
  Eigen::Vector3d position_m = Eigen::Vector3d::Zero();
  std::vector<ptz::sim::TargetTruth> truth;
#endif
  TimeNs start_ns = 0;
  // Renderer thread -> fill callback: the newest rendered image (swapped under image_mutex).
  std::thread render_thread;
  std::atomic<bool> stop_render{false};
  std::mutex image_mutex;
  std::vector<std::uint8_t> front, back;
  std::atomic<std::uint64_t> fresh_images{0}, sent_images{0};
};

// A slow pan across the scene so that consecutive frames differ (world ENU; camera x right, y down,
// z forward). Looking north at the horizon at t = 0.
Eigen::Isometry3d camera_pose_at(const Eigen::Vector3d& position_m, double t_s) {
  constexpr double kPanRateRadS = 0.05;
  const Eigen::Matrix3d north_level = (Eigen::Matrix3d() << 1, 0, 0, 0, 0, 1, 0, -1, 0).finished();
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.linear() = Eigen::AngleAxisd(-kPanRateRadS * t_s, Eigen::Vector3d::UnitZ()).toRotationMatrix() *
                  north_level;
  pose.translation() = position_m;
  return pose;
}

#ifdef PTZ_BENCH_HAVE_SIM
// The simulator renders each camera on its own thread at normal priority, as fast as it can up to
// the frame rate; the fake camera sends the newest image. On the rig the camera is separate
// hardware: the renderer's cost must not sit in the camera's send path.
void render_loop(BenchCamera* cam) {
  const auto period = std::chrono::duration<double>(1.0 / kFps);
  auto next = std::chrono::steady_clock::now();
  const std::size_t n = static_cast<std::size_t>(kWidth) * kHeight;
  cam->back.assign(n, 0);
  for (std::uint64_t k = 0; !cam->stop_render.load(); ++k) {
    const auto t0 = std::chrono::steady_clock::now();
    const double t_s = static_cast<double>(realtime_ns() - cam->start_ns) * 1e-9;
    const Eigen::Vector3d position = cam->position_m;
    cam->renderer->render([&](double t) { return camera_pose_at(position, t); }, t_s, k,
                          cam->back.data(), &cam->truth);
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    {
      std::lock_guard<std::mutex> lock(cam->image_mutex);
      cam->front.swap(cam->back);
      if (cam->back.size() != n) cam->back.assign(n, 0);
    }
    cam->fresh_images.fetch_add(1);
    {
      std::lock_guard<std::mutex> lock(cam->render_mutex);
      cam->render_ms.push_back(ms);
    }
    next += std::chrono::duration_cast<std::chrono::steady_clock::duration>(period);
    const auto now = std::chrono::steady_clock::now();
    if (next > now) std::this_thread::sleep_until(next);
    else next = now;
  }
}
#endif

// Runs on the fake camera's thread, once per frame period.
void fill(ArvBuffer* buffer, void* data, guint32 /*exposure_us*/, guint32 /*gain*/,
          ArvPixelFormat /*format*/) {
  auto* cam = static_cast<BenchCamera*>(data);
  size_t ignored = 0;
  auto* pixels = static_cast<std::uint8_t*>(const_cast<void*>(arv_buffer_get_data(buffer, &ignored)));
  const int w = arv_buffer_get_image_width(buffer), h = arv_buffer_get_image_height(buffer);
  if (pixels == nullptr || w <= 0 || h <= 0) return;
  const std::uint64_t n = cam->sent_images.fetch_add(1);
  if (n == 0) {
    sched_param param{};
    param.sched_priority = kCameraPriority;
    pthread_setschedparam(pthread_self(), SCHED_FIFO, &param);
  }
  const std::size_t size = static_cast<std::size_t>(w) * h;
  bool copied = false;
  {
    std::lock_guard<std::mutex> lock(cam->image_mutex);
    if (cam->front.size() == size) {
      std::memcpy(pixels, cam->front.data(), size);
      copied = true;
    }
  }
  if (!copied) {
    std::memset(pixels, kBackground, size);
    const int x0 = static_cast<int>((n * kStepPx) % static_cast<std::uint64_t>(std::max(1, w - kSquare)));
    for (int y = h / 2 - kSquare / 2; y < std::min(h, h / 2 + kSquare / 2); ++y) {
      std::memset(pixels + static_cast<size_t>(y) * w + x0, kForeground, kSquare);
    }
  }
  // The exposure/readout of this simulated frame ends now: stamp it so.
  arv_buffer_set_timestamp(buffer, static_cast<guint64>(realtime_ns()));
}

struct ConsumerResult {
  std::vector<double> latency_ms;
  // The latency split where Aravis's stream thread completed the frame (Frame::received_ns):
  // camera -> completed (packetisation, loopback, the stream thread's reassembly) and
  // completed -> consumer (the driver's hand-off: wake-up and copy).
  std::vector<double> transport_ms, handoff_ms;
  std::uint64_t complete = 0, incomplete = 0, first_id = 0, last_id = 0;
  bool any = false;
  std::string last_error;
};

// Runs inside the private network namespace. Returns the camera part of the JSON.
nlohmann::json run_cameras(double seconds) {
  nlohmann::json out;
  std::string renderer_name = "moving-square (cheap pattern: memset + 64x64 square)";
  std::vector<std::unique_ptr<BenchCamera>> cams;
  const char* names[] = {"master", "slave"};
  const char* addresses[] = {"127.0.0.1", "127.0.0.2"};
#ifdef PTZ_BENCH_HAVE_SIM
  std::unique_ptr<ptz::sim::Scenario> scenario;
  std::unique_ptr<ptz::sim::World> world;
  std::vector<ptz::sim::Panorama> panoramas;
  try {
#ifdef PTZ_SIM_SCENARIO_DIR
    const auto path = std::filesystem::path(PTZ_SIM_SCENARIO_DIR) / "default.toml";
#else
    const auto path = std::filesystem::path(__FILE__).parent_path().parent_path() / "sim" /
                      "scenarios" / "default.toml";
#endif
    scenario = std::make_unique<ptz::sim::Scenario>(ptz::sim::load_scenario(path.string()));
    world = std::make_unique<ptz::sim::World>(*scenario);
    renderer_name = "sim::CameraRenderer (sim/scenarios/default.toml, camera specs resized to 1024x1024)";
  } catch (const std::exception& e) {
    renderer_name += std::string(" (simulator renderer unavailable: ") + e.what() + ")";
    scenario.reset();
  }
#endif
  const TimeNs start = realtime_ns();
  for (int i = 0; i < 2; ++i) {
    auto cam = std::make_unique<BenchCamera>();
    cam->name = names[i];
    cam->address = addresses[i];
    cam->serial = std::string("BENCH-") + names[i];
    cam->index = i;
    cam->start_ns = start;
#ifdef PTZ_BENCH_HAVE_SIM
    if (scenario) {
      const ptz::sim::CameraSpec* spec_in = scenario->camera(names[i]);
      ptz::sim::CameraSpec spec = spec_in != nullptr ? *spec_in : scenario->cameras.at(0);
      // Keep the principal point where it was relative to the image centre.
      spec.lens.cx_px += 0.5 * (kWidth - spec.width);
      spec.lens.cy_px += 0.5 * (kHeight - spec.height);
      spec.width = kWidth;
      spec.height = kHeight;
      spec.pixel_format = ptz::drivers::PixelFormat::kMono8;
      spec.frame_rate_hz = kFps;
      spec.exposure_s = kExposureS;
      cam->position_m = scenario->gimbal(spec.gimbal).position_m;
      auto model = ptz::sim::CameraRenderer::make_model(spec, spec.lens.zoom);
      const double pad = ptz::sim::CameraRenderer::max_field_angle(*model);
      panoramas.reserve(2);
      panoramas.push_back(world->render_panorama(cam->position_m, pad + 0.5));
      cam->renderer = std::make_unique<ptz::sim::CameraRenderer>(spec, *world, panoramas.back(), i);
    }
#endif
    cam->gv = arv_gv_fake_camera_new_full(cam->address.c_str(), cam->serial.c_str(), nullptr);
    if (cam->gv == nullptr || !arv_gv_fake_camera_is_running(cam->gv)) {
      out["error"] = "fake camera did not start on " + cam->address;
      return out;
    }
    arv_fake_camera_set_fill_pattern(arv_gv_fake_camera_get_fake_camera(cam->gv), fill, cam.get());
#ifdef PTZ_BENCH_HAVE_SIM
    if (cam->renderer) cam->render_thread = std::thread(render_loop, cam.get());
#endif
    cams.push_back(std::move(cam));
  }

  std::vector<std::unique_ptr<AravisCamera>> drivers;
  for (const auto& cam : cams) {
    AravisCameraOptions o;
    o.name = cam->name;
    o.serial = cam->serial;
    o.region_width = kWidth;
    o.region_height = kHeight;
    o.frame_rate_hz = kFps;
    o.exposure_s = kExposureS;
    o.packet_size_bytes = kPacketSize;
    o.stream_thread_priority = kReceivePriority;
    drivers.push_back(std::make_unique<AravisCamera>(o));
  }
  for (auto& d : drivers) d->configure();
  for (auto& d : drivers) d->activate();

  std::vector<ConsumerResult> results(drivers.size());
  std::vector<CameraCounters> at_start(drivers.size());
  std::atomic<bool> measuring{false}, stop{false};
  std::vector<char> consumer_fifo(drivers.size(), 0);
  std::vector<std::thread> consumers;
  for (std::size_t i = 0; i < drivers.size(); ++i) {
    consumers.emplace_back([&, i] {
      sched_param param{};
      param.sched_priority = kReceivePriority;
      consumer_fifo[i] = pthread_setschedparam(pthread_self(), SCHED_FIFO, &param) == 0;
      Frame frame;
      ConsumerResult& r = results[i];
      r.latency_ms.reserve(static_cast<std::size_t>(seconds * kFps * 1.2));
      while (!stop.load()) {
        const CycleResult got = drivers[i]->take_latest(&frame, kTakeTimeoutNs);
        const TimeNs now = realtime_ns();
        if (!got.is_ok()) {
          r.last_error = got.error;
          continue;
        }
        if (!measuring.load()) continue;
        if (!r.any) r.first_id = frame.frame_id;
        r.any = true;
        r.last_id = frame.frame_id;
        if (frame.status == FrameStatus::kComplete) {
          ++r.complete;
          r.latency_ms.push_back(static_cast<double>(now - frame.device_timestamp_ns) / kNsPerMs);
          const TimeNs realtime_minus_steady = now - steady_ns();
          const TimeNs completed = frame.received_ns + realtime_minus_steady;
          r.transport_ms.push_back(static_cast<double>(completed - frame.device_timestamp_ns) /
                                   kNsPerMs);
          r.handoff_ms.push_back(static_cast<double>(now - completed) / kNsPerMs);
        } else {
          ++r.incomplete;
        }
      }
    });
  }
  std::this_thread::sleep_for(std::chrono::duration<double>(kWarmupS));
  for (std::size_t i = 0; i < drivers.size(); ++i) at_start[i] = drivers[i]->counters();
  std::vector<std::uint64_t> fresh_at_start;
  for (auto& cam : cams) {
    std::lock_guard<std::mutex> lock(cam->render_mutex);
    cam->render_ms.clear();
    fresh_at_start.push_back(cam->fresh_images.load());
  }
  measuring.store(true);
  std::this_thread::sleep_for(std::chrono::duration<double>(seconds));
  stop.store(true);
  for (auto& t : consumers) t.join();
  std::vector<std::uint64_t> fresh_images;
  for (auto& cam : cams) {
    fresh_images.push_back(cam->fresh_images.load() - fresh_at_start[fresh_images.size()]);
    cam->stop_render.store(true);
    if (cam->render_thread.joinable()) cam->render_thread.join();
  }

  nlohmann::json cameras = nlohmann::json::array();
  nlohmann::json details = nlohmann::json::array();
  for (std::size_t i = 0; i < drivers.size(); ++i) {
    const ConsumerResult& r = results[i];
    const CameraCounters c = drivers[i]->counters();
    const double sent = r.any ? static_cast<double>(r.last_id - r.first_id + 1) : 0.0;
    const double drop = sent > 0 ? 1.0 - static_cast<double>(r.complete) / sent : 1.0;
    cameras.push_back({{"name", cams[i]->name},
                       {"width", kWidth},
                       {"height", kHeight},
                       {"fps", kFps},
                       {"latency_p50_ms", percentile(r.latency_ms, 0.5)},
                       {"latency_p99_ms", percentile(r.latency_ms, 0.99)},
                       {"transport_p50_ms", percentile(r.transport_ms, 0.5)},
                       {"transport_p99_ms", percentile(r.transport_ms, 0.99)},
                       {"handoff_p50_ms", percentile(r.handoff_ms, 0.5)},
                       {"handoff_p99_ms", percentile(r.handoff_ms, 0.99)},
                       {"drop_fraction", drop}});
    std::vector<double> render_ms;
    {
      std::lock_guard<std::mutex> lock(cams[i]->render_mutex);
      render_ms = cams[i]->render_ms;
    }
    details.push_back({{"name", cams[i]->name},
                       {"frames_sent", sent},
                       {"frames_complete", r.complete},
                       {"frames_incomplete", r.incomplete},
                       {"latency_max_ms", r.latency_ms.empty() ? 0.0
                                                               : *std::max_element(r.latency_ms.begin(),
                                                                                   r.latency_ms.end())},
                       {"images_rendered", fresh_images[i]},
                       {"render_ms_p50", percentile(render_ms, 0.5)},
                       {"render_ms_p99", percentile(render_ms, 0.99)},
                       {"packet_size_bytes", drivers[i]->packet_size_bytes()},
                       {"missing_packets", c.missing_packets - at_start[i].missing_packets},
                       {"resent_packets", c.resent_packets - at_start[i].resent_packets},
                       {"failed", c.failed - at_start[i].failed},
                       {"underruns", c.underruns - at_start[i].underruns},
                       {"dropped_by_us", c.dropped_by_us - at_start[i].dropped_by_us},
                       {"missing_frames", c.missing_frames - at_start[i].missing_frames},
                       {"reconnects", c.reconnects},
                       {"consumer_sched_fifo", consumer_fifo[i] != 0},
                       {"warnings", drivers[i]->warnings()},
                       {"last_error", r.last_error}});
  }
  for (auto& d : drivers) d->deactivate();
  drivers.clear();
  for (auto& cam : cams) g_object_unref(cam->gv);
  out["cameras"] = cameras;
  out["camera_details"] = details;
  out["camera_renderer"] = renderer_name;
  return out;
}

// Forks the camera part into a private network namespace and reads its JSON back through a pipe.
nlohmann::json cameras_in_netns(double seconds) {
  int fds[2];
  if (pipe(fds) != 0) return {{"error", "pipe failed"}};
  const ptz::test::NetnsRun run = ptz::test::run_in_private_netns(
      [&] {
        close(fds[0]);
        std::string text;
        try {
          text = run_cameras(seconds).dump();
        } catch (const std::exception& e) {
          text = nlohmann::json{{"error", e.what()}}.dump();
        }
        for (std::size_t done = 0; done < text.size();) {
          const ssize_t n = write(fds[1], text.data() + done, text.size() - done);
          if (n <= 0) break;
          done += static_cast<std::size_t>(n);
        }
        close(fds[1]);
        return 0;
      },
      {"127.0.0.2"}, std::chrono::seconds(static_cast<int>(seconds) + 120));
  close(fds[1]);
  std::string text;
  char chunk[4096];
  for (ssize_t n; (n = read(fds[0], chunk, sizeof(chunk))) > 0;) text.append(chunk, n);
  close(fds[0]);
  if (!run.available) return {{"error", run.why}};
  if (text.empty()) return {{"error", "camera child produced nothing: " + run.why}};
  return nlohmann::json::parse(text, nullptr, false);
}

ptz::bench::SuiteResult run_drivers(const ptz::bench::SuiteArgs& args) {
  const double seconds = args.quick ? kSecondsQuick : kSecondsFull;
  ptz::bench::SuiteResult result;
  result.speed_axis = "p99 delivery latency [ms]";
  result.error_axis = "drop fraction";
  nlohmann::json& j = result.json;
  j["suite"] = "drivers";
  j["seconds"] = seconds;
  // The camera part first: it forks, and the process is still single-threaded here.
  const nlohmann::json cams = cameras_in_netns(seconds);
  if (cams.is_discarded() || cams.contains("error")) {
    j["cameras"] = nlohmann::json::array();
    j["cameras_error"] = cams.is_discarded() ? "unparseable camera JSON" : cams["error"];
  } else {
    for (const auto& [key, value] : cams.items()) j[key] = value;
    for (const auto& cam : j["cameras"]) {
      result.points.push_back({"camera", cam["name"].get<std::string>(),
                               cam["latency_p99_ms"].get<double>(),
                               std::max(cam["drop_fraction"].get<double>(), kNoDropFloor)});
    }
  }
  // The CANopen and Modbus parts, when their suites are compiled in.
  j["csp"] = nullptr;
  j["sdo_roundtrip_us_p50"] = nullptr;
  j["modbus_roundtrip_us_p50"] = nullptr;
  nlohmann::json missing = nlohmann::json::array();
  for (const char* name : {"drivers.canopen", "drivers.modbus"}) {
    const auto& all = ptz::bench::suites();
    const auto it = std::find_if(all.begin(), all.end(),
                                 [&](const ptz::bench::SuiteInfo& s) { return s.name == name; });
    if (it == all.end()) {
      missing.push_back(name);
      continue;
    }
    ptz::bench::SuiteResult part = it->run(args);
    for (const auto& [key, value] : part.json.items()) {
      if (key != "suite" && key != "seconds") j[key] = value;
    }
    for (auto& p : part.points) result.points.push_back(std::move(p));
  }
  if (!missing.empty()) j["suites_missing"] = missing;
  return result;
}

}  // namespace

PTZ_BENCH_SUITE("drivers",
                "two 1 MP GigE Vision streams (latency, drops) + CANopen CSP/SDO + Modbus round trips",
                run_drivers);
