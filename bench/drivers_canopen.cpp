// Suite "drivers.canopen": CiA 402 cyclic synchronous position tracking and SDO round trips,
// through the real protocol: CanopenAxis -> CanopenBus (SYNC producer) -> UDP frame transport ->
// hub -> simulated CiA 402 drive (sim::canopen::SlaveHost, its own thread) on loopback.
//
// CSP: a 0.5 Hz sinusoid of amplitude 0.2 rad around 0 at a 100 Hz SYNC for 60 s (--quick: 5 s).
// Each time a TPDO sample arrives the loop writes the reference at CanopenAxis::setpoint_time_ns()
// (when that set-point will have been reached). Following error = reported position actual minus
// the reference at the sample's measurement time (its SYNC), over the run after a 0.5 s lead-in;
// it contains the drive's servo lag, interpolation, encoder quantisation (20 bits) and the
// loopback/thread latency of the set-points. Also reported: the drive's own following error
// (0x60F4 = demand - actual, via TPDO2) is not used; samples, cycle overruns and missed samples.
//
// SDO: median and p99 of an expedited upload of the statusword (request -> reply), 2000 times
// (--quick: 200), while SYNC runs.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <numbers>
#include <string>
#include <thread>
#include <vector>

#include "bench/bench.hpp"
#include "drivers/canopen/canopen_axis.hpp"
#include "drivers/canopen/udp_transport.hpp"
#include "sim/canopen/cia402_slave.hpp"

namespace {

namespace dc = ptz::drivers::canopen;
using ptz::drivers::AxisMode;
using ptz::drivers::AxisState;
using ptz::drivers::TimeNs;

constexpr std::uint8_t kNode = 1;
constexpr double kSyncHz = 100.0;
constexpr double kSineHz = 0.5;
constexpr double kAmplitudeRad = 0.2;
constexpr double kSecondsFull = 60.0;
constexpr double kSecondsQuick = 5.0;
constexpr double kLeadInS = 0.5;
constexpr int kSdoFull = 2000;
constexpr int kSdoQuick = 200;
constexpr double kNsPerS = 1e9;
constexpr double kMradPerRad = 1000.0;
constexpr double kP99 = 0.99;
constexpr int kRealtimePriority = 50;
constexpr double kBenchMasterHeartbeatTimeoutS = 0.5;

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
}

ptz::bench::SuiteResult run_canopen(const ptz::bench::SuiteArgs& args) {
  ptz::bench::SuiteResult result;
  result.speed_axis = "SYNC period (us)";
  result.error_axis = "CSP following error RMS (mrad)";

  dc::UdpCanHub hub(0, dc::kDefaultUdpHubAddress, kRealtimePriority);
  dc::UdpTransportOptions t;
  t.hub_port = hub.port();
  ptz::sim::canopen::Cia402SlaveOptions so;
  so.node_id = kNode;
  so.dynamics.encoder_bits = 20;
  so.dynamics.max_velocity_rad_s = 2.0;
  so.dynamics.max_acceleration_rad_s2 = 10.0;
  so.dynamics.quick_stop_deceleration_rad_s2 = 20.0;
  // Real-time priority for the SYNC/receive threads and the simulated drive's thread, as the daemon
  // would run them (ignored where refused; the JSON says so).
  ptz::sim::canopen::SlaveHost host(std::make_unique<dc::UdpCanTransport>(t), {so}, kRealtimePriority);
  dc::CanopenBusOptions bo;
  bo.sync_hz = kSyncHz;
  bo.realtime_priority = kRealtimePriority;
  dc::CanopenBus bus(std::make_unique<dc::UdpCanTransport>(t), bo);
  dc::CanopenAxisOptions ao;
  ao.name = "bench";
  ao.node_id = kNode;
  ao.encoder_bits = so.dynamics.encoder_bits;
  ao.limits.min_rad = -1.0;
  ao.limits.max_rad = 1.0;
  ao.limits.max_velocity_rad_s = 1.5;
  ao.limits.max_acceleration_rad_s2 = 8.0;
  ao.homing_method = dc::kHomingOnCurrentPosition;
  // This measures tracking, not the heartbeat fault (tested in CanopenAxisItest): a consumer time
  // that survives scheduling stalls of the shared CI machine.
  ao.master_heartbeat_timeout_s = kBenchMasterHeartbeatTimeoutS;
  ao.drive_heartbeat_timeout_s = kBenchMasterHeartbeatTimeoutS;
  dc::CanopenAxis axis(bus, ao);
  axis.configure();
  axis.activate();

  // SDO round trips.
  const int sdo_n = args.quick ? kSdoQuick : kSdoFull;
  std::vector<double> sdo_us;
  sdo_us.reserve(sdo_n);
  int sdo_failures = 0;
  for (int i = 0; i < sdo_n; ++i) {
    const auto start = std::chrono::steady_clock::now();
    const dc::SdoResult r = axis.sdo_upload(dc::od::kStatusword);
    const auto stop = std::chrono::steady_clock::now();
    if (!r.ok()) {
      ++sdo_failures;
      continue;
    }
    sdo_us.push_back(std::chrono::duration<double, std::micro>(stop - start).count());
  }

  // CSP tracking. The set-point loop plays the daemon's control thread: real-time too, below the bus.
  (void)ptz::drivers::set_realtime_priority(kRealtimePriority - 1);
  axis.set_mode(AxisMode::kCyclicSynchronousPosition);
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  const double seconds = args.quick ? kSecondsQuick : kSecondsFull;
  const TimeNs t0 = axis.setpoint_time_ns();
  const auto reference = [&](TimeNs at) {
    const double s = static_cast<double>(at - t0) / kNsPerS;
    return s <= 0.0 ? 0.0 : kAmplitudeRad * std::sin(2.0 * std::numbers::pi * kSineHz * s);
  };
  const std::uint64_t overruns_before = bus.counters().cycle_overruns.load();
  std::uint64_t seen = axis.samples();
  const std::uint64_t first_sample = seen;
  double sum_sq = 0.0, max_abs = 0.0;
  std::size_t n = 0;
  int write_errors = 0, read_errors = 0;
  std::string first_error;
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (std::chrono::steady_clock::now() < end) {
    if (axis.samples() == seen) {
      std::this_thread::sleep_for(std::chrono::microseconds(200));
      continue;
    }
    seen = axis.samples();
    AxisState s;
    const auto rr = axis.read(&s);
    if (!rr.is_ok()) {
      if (read_errors++ == 0) first_error = rr.error;
    }
    if (static_cast<double>(s.measured_at_ns - t0) > kLeadInS * kNsPerS) {
      const double e = s.position_rad - reference(s.measured_at_ns);
      sum_sq += e * e;
      max_abs = std::max(max_abs, std::abs(e));
      ++n;
    }
    if (!axis.write_position(reference(axis.setpoint_time_ns())).is_ok()) ++write_errors;
  }
  const std::uint64_t samples = seen - first_sample;
  const double expected_samples = seconds * kSyncHz;
  axis.set_mode(AxisMode::kProfilePosition);
  axis.deactivate();

  const double rms = n > 0 ? std::sqrt(sum_sq / static_cast<double>(n)) : 0.0;
  nlohmann::json csp = {
      {"sync_hz", kSyncHz},
      {"sine_hz", kSineHz},
      {"amplitude_rad", kAmplitudeRad},
      {"seconds", seconds},
      {"following_error_rms_mrad", rms * kMradPerRad},
      {"following_error_max_mrad", max_abs * kMradPerRad},
      {"samples", samples},
      {"samples_missed", std::max(0.0, expected_samples - static_cast<double>(samples))},
      {"cycle_overruns", bus.counters().cycle_overruns.load() - overruns_before},
      {"read_errors", read_errors},
      {"write_errors", write_errors},
      {"first_error", first_error},
      {"encoder_bits", so.dynamics.encoder_bits},
      {"realtime_priority", bus.counters().realtime_refused.load() ? 0 : kRealtimePriority},
  };
  result.json = {
      {"suite", "drivers.canopen"},
      {"transport", "udp loopback hub (one struct can_frame per datagram)"},
      {"csp", csp},
      {"sdo_roundtrip_us_p50", ptz::bench::median(sdo_us)},
      {"sdo_roundtrip_us_p99", percentile(sdo_us, kP99)},
      {"sdo_samples", sdo_us.size()},
      {"sdo_failures", sdo_failures},
  };
  result.points.push_back({"canopen_csp", "100 Hz SYNC", 1e6 / kSyncHz, rms * kMradPerRad});
  return result;
}

}  // namespace

PTZ_BENCH_SUITE("drivers.canopen",
                "CiA 402 CSP tracking of a 0.5 Hz sinusoid at 100 Hz SYNC + SDO round trip, UDP loopback",
                run_canopen);
