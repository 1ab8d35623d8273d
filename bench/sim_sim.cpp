// Suite "sim": cost of the simulated rig.
//  - ms_per_frame_1mp: thread CPU ms to render one frame of the default scenario's master camera
//    (backdrop warp, targets, noise), scaled to 1 MP; static and slewing (motion blur) poses.
//  - two_cameras_30fps_core_fraction: process CPU time / wall time of a simulator process that
//    renders and serves both cameras of the default scenario (scaled to 1 MP each, 30 fps) as
//    GigE Vision fake cameras while a separate client process pulls both streams (8000-byte
//    packets). Needs a private network namespace (unshare -rn); if that is impossible the number is
//    rendering only (60 * ms_per_frame_1mp / 1000) and "core_fraction_mode" says so.
//  - ms_per_frame_1mp_moving: the same with the gimbal panning between frames (as in the virtual
//    run), so that every frame warps the backdrop again (the static figure reuses it).
//  - virtual_speedup: scenario seconds per wall second of the default scenario on the virtual
//    clock (both cameras, autopilot slewing the gimbals; the slave camera renders on its own
//    thread), and per CPU second (virtual_speedup_cpu); virtual_speedup_serial(_cpu): the same
//    run on one thread (identical frames: virtual_hashes_match).
#include <sched.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>

#include <opencv2/core/utility.hpp>

#include "bench/bench.hpp"
#include "sim/fake_camera.hpp"
#include "sim/inprocess.hpp"
#include "sim/rig_sim.hpp"
#include "sim/scenario.hpp"

namespace {

using namespace ptz::sim;

constexpr double kMegapixel = 1e6;
constexpr int kServePacketSize = 8000;

double thread_cpu_s() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}
double process_cpu_s() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}
double wall_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

Scenario default_scenario() {
  return load_scenario(std::string(PTZ_SIM_SCENARIO_DIR) + "/default.toml");
}

std::string self_dir() {
  char buf[4096] = {};
  const ssize_t n = readlink("/proc/self/exe", buf, sizeof(buf) - 1);
  std::string p = n > 0 ? std::string(buf, static_cast<size_t>(n)) : std::string();
  return p.substr(0, p.rfind('/'));
}

std::string slurp(const std::string& path) {
  std::ifstream in(path);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// Serves the default scenario with ptztrack-sim inside `unshare -rn` (127.0.0.2/3 on lo) while
// `ptztrack-sim --pull` streams both cameras for `pull_s` seconds with 8000-byte packets, then
// stops the simulator. Returns its statistics line (JSON) or an empty object.
nlohmann::json measure_serving(double pull_s) {
  const std::string sim = self_dir() + "/ptztrack-sim";
  const std::string dir = "/tmp/ptz_bench_sim_" + std::to_string(getpid());
  const std::string script =
      "set -e; mkdir -p " + dir + "; ip link set lo up; ip addr add 127.0.0.2/8 dev lo; "
      "ip addr add 127.0.0.3/8 dev lo; " + sim + " --scenario " + PTZ_SIM_SCENARIO_DIR +
      "/default.toml --duration 600 >" + dir + "/sim.json 2>" + dir + "/sim.err & pid=$!; "
      "for i in $(seq 600); do arv-tool-0.8 2>/dev/null | grep -q PTZSIM-S && break; sleep 0.2; done; " +
      sim + " --pull PTZSIM-M,PTZSIM-S --seconds " + std::to_string(pull_s) +
      " --packet-size " + std::to_string(kServePacketSize) + " >" + dir + "/pull.json; "
      "kill -TERM $pid; wait $pid";
  const std::string cmd = "unshare -rn sh -c '" + script + "' >/dev/null 2>&1";
  nlohmann::json out = nlohmann::json::object();
  if (std::system(cmd.c_str()) != 0) return out;
  try {
    out = nlohmann::json::parse(slurp(dir + "/sim.json"));
    nlohmann::json pulls = nlohmann::json::array();
    std::istringstream lines(slurp(dir + "/pull.json"));
    for (std::string l; std::getline(lines, l);) pulls.push_back(nlohmann::json::parse(l));
    out["pull"] = pulls;
  } catch (const std::exception&) {
    out = nlohmann::json::object();
  }
  std::system(("rm -rf " + dir).c_str());
  return out;
}

}  // namespace

namespace {

ptz::bench::SuiteResult run(const ptz::bench::SuiteArgs& args) {
  ptz::bench::SuiteResult result;
  const nlohmann::json served = measure_serving(args.quick ? 3.0 : 8.0);

  Scenario s = default_scenario();
  RigSim rig(s);
  // Single-threaded OpenCV, as ptztrack-sim runs it (restored at the end).
  const int cv_threads = cv::getNumThreads();
  cv::setNumThreads(1);
  const CameraSpec& master = s.cameras.front();
  const double mp = master.width * master.height / kMegapixel;
  std::vector<std::uint8_t> frame(static_cast<size_t>(master.width * master.height));
  std::vector<TargetTruth> truth;
  CameraRenderer& r = rig.renderer(0);
  const auto& kin = rig.kinematics(GimbalRole::kMaster);
  const int n = args.quick ? 10 : 40;
  std::vector<double> still_ms, slew_ms, moving_ms;
  for (int i = 0; i < n; ++i) {
    constexpr double kPanStepRad = 0.01;  // per frame: 18 deg/s at 30 fps
    const double t = 1.0 + i * 0.033;
    const double c0 = thread_cpu_s();
    r.render([&](double) { return kin.world_from_camera({0.3 + kPanStepRad * (i + 1), -0.03}); }, t,
             static_cast<std::uint64_t>(i), frame.data(), &truth);
    moving_ms.push_back((thread_cpu_s() - c0) * 1e3 / mp);
  }
  for (int i = 0; i < n; ++i) {
    const double t = 1.0 + i * 0.033;
    const double c0 = thread_cpu_s();
    r.render([&](double) { return kin.world_from_camera({0.3, -0.03}); }, t, static_cast<std::uint64_t>(i),
             frame.data(), &truth);
    still_ms.push_back((thread_cpu_s() - c0) * 1e3 / mp);
    constexpr double kSlewRateRadS = 1.0;  // 57 deg/s: ~18 px of blur per 4 ms exposure
    const double c1 = thread_cpu_s();
    r.render([&](double tt) { return kin.world_from_camera({0.3 + kSlewRateRadS * (tt - t), -0.03}); },
             t, static_cast<std::uint64_t>(i), frame.data(), &truth);
    slew_ms.push_back((thread_cpu_s() - c1) * 1e3 / mp);
  }
  const double ms_1mp = ptz::bench::median(still_ms);
  const double ms_slew = ptz::bench::median(slew_ms);
  const double ms_moving = ptz::bench::median(moving_ms);

  const double virtual_s = args.quick ? 2.0 : 10.0;
  struct Timed {
    VirtualRunResult r;
    double wall_s = 0.0, cpu_s = 0.0;
  };
  auto timed_virtual_run = [&](bool parallel) {
    RigSim vrig(s);
    Timed out;
    const double w0 = wall_s(), cpu0 = process_cpu_s();
    VirtualRunOptions vo;
    vo.duration_s = virtual_s;
    vo.parallel_cameras = parallel;
    out.r = run_virtual(vrig, vo);
    out.wall_s = wall_s() - w0;
    out.cpu_s = process_cpu_s() - cpu0;
    return out;
  };
  const Timed serial = timed_virtual_run(false);
  const Timed parallel = timed_virtual_run(true);
  const VirtualRunResult& vr = parallel.r;
  const double vwall = parallel.wall_s, vcpu = parallel.cpu_s;

  double core_fraction = 0.06 * ms_1mp;  // rendering only: 60 frames/s * ms / 1000
  std::string mode = "render_only (serving in a network namespace failed)";
  const bool ok = served.contains("window_s") && served["window_s"].get<double>() > 0.5 &&
                  served["cpu_s"].get<double>() > 0.0;
  if (ok) {
    // Scale the measured process CPU to 2 x 1 MP at 30 fps from what was actually served.
    double pixels = 0.0;
    for (const auto& c : s.cameras) {
      pixels += static_cast<double>(c.width * c.height) *
                served["window_frames"][c.name].get<double>();
    }
    const double pixel_rate = pixels / served["window_s"].get<double>();
    const double target = 60.0 * kMegapixel;  // two 1 MP cameras at 30 fps
    core_fraction = served["cpu_s"].get<double>() / served["window_s"].get<double>() * target /
                    std::max(pixel_rate, 1.0);
    mode = "served (ptztrack-sim process CPU while ptztrack-sim --pull streams both cameras)";
  }
  result.json = {{"suite", "sim"},
                 {"ms_per_frame_1mp", ms_1mp},
                 {"two_cameras_30fps_core_fraction", core_fraction},
                 {"virtual_speedup", virtual_s / vwall},
                 {"ms_per_frame_1mp_slewing", ms_slew},
                 {"ms_per_frame_1mp_moving", ms_moving},
                 {"virtual_speedup_cpu", virtual_s / vcpu},
                 {"virtual_speedup_serial", virtual_s / serial.wall_s},
                 {"virtual_speedup_serial_cpu", virtual_s / serial.cpu_s},
                 {"virtual_hashes_match", serial.r.combined_hash == vr.combined_hash},
                 {"render_avx2", render_uses_avx2()},
                 {"virtual_frames", vr.frames},
                 {"core_fraction_mode", mode},
                 {"served", served},
                 {"frame_size", {master.width, master.height}}};
  cv::setNumThreads(cv_threads);
  result.speed_axis = "ms per 1 MP frame";
  result.error_axis = "core fraction (2 cameras, 30 fps)";
  result.points.push_back({"render", "static", ms_1mp, 0.06 * ms_1mp});
  result.points.push_back({"render", "slewing", ms_slew, 0.06 * ms_slew});
  result.points.push_back({"render", "moving", ms_moving, 0.06 * ms_moving});
  if (ok) result.points.push_back({"served", "two cameras", ms_1mp, core_fraction});
  return result;
}

}  // namespace

PTZ_BENCH_SUITE("sim", "simulated rig: render cost, serving two cameras, virtual-clock speed-up", run);
