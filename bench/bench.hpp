// ptztrack-bench suite registry. Each suite lives in its own suite_<name>.cpp and registers itself
// with PTZ_BENCH_SUITE. A suite prints nothing on stdout itself: it returns its JSON object and the
// speed-against-error points that `./ptz bench` plots.
#pragma once

#include <sched.h>

#include <algorithm>
#include <chrono>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/statistics.hpp"

namespace ptz::bench {

struct SuiteArgs {
  bool quick = false;     // --quick: fewer trials (smoke runs in tests)
  std::string data_dir;   // ../shared/data, or PTZ_SHARED_DATA_DIR
};

// One point of the speed-against-error plot: `series` groups points into one plotted line/colour.
struct PlotPoint {
  std::string series;
  std::string label;
  double speed = 0.0;  // cost, e.g. ns per call (x axis, log scale)
  double error = 0.0;  // error, e.g. RMSE (y axis, log scale)
};

struct SuiteResult {
  nlohmann::json json;
  std::string speed_axis = "cost";
  std::string error_axis = "error";
  std::vector<PlotPoint> points;
};

using SuiteFn = std::function<SuiteResult(const SuiteArgs&)>;

struct SuiteInfo {
  std::string name;
  std::string description;
  SuiteFn run;
};

std::vector<SuiteInfo>& suites();

struct SuiteRegistrar {
  SuiteRegistrar(std::string name, std::string description, SuiteFn fn) {
    suites().push_back({std::move(name), std::move(description), std::move(fn)});
  }
};

#define PTZ_BENCH_SUITE(name, description, fn) \
  static ::ptz::bench::SuiteRegistrar ptz_bench_registrar_##fn(name, description, fn)

using core::median;  // copies its sample: fine outside timed loops

// Median ns per call of `fn(i)` for i in [0, n), over `repeats` timed passes.
template <typename Fn>
double median_ns_per_call(size_t n, int repeats, Fn&& fn) {
  std::vector<double> per_pass;
  for (int r = 0; r < repeats; ++r) {
    const auto start = std::chrono::steady_clock::now();
    for (size_t i = 0; i < n; ++i) fn(i);
    const auto stop = std::chrono::steady_clock::now();
    per_pass.push_back(std::chrono::duration<double, std::nano>(stop - start).count() /
                       static_cast<double>(n));
  }
  return median(per_pass);
}

// Keeps the calling thread on the CPU it runs on while alive, so that a suite's timings of ours
// and of its baseline come from one core (this machine's two cores time the same code 1.45x
// apart: docs/geometry.md). Threads started meanwhile inherit it: for single-threaded suites.
// cpu() is -1 when the kernel refused; the affinity is restored at destruction.
class PinToCurrentCpu {
 public:
  PinToCurrentCpu() {
    if (sched_getaffinity(0, sizeof(saved_), &saved_) != 0) return;
    const int cpu = sched_getcpu();
    if (cpu < 0) return;
    cpu_set_t one;
    CPU_ZERO(&one);
    CPU_SET(cpu, &one);
    if (sched_setaffinity(0, sizeof(one), &one) == 0) cpu_ = cpu;
  }
  ~PinToCurrentCpu() {
    if (cpu_ >= 0) sched_setaffinity(0, sizeof(saved_), &saved_);
  }
  PinToCurrentCpu(const PinToCurrentCpu&) = delete;
  PinToCurrentCpu& operator=(const PinToCurrentCpu&) = delete;
  int cpu() const { return cpu_; }

 private:
  cpu_set_t saved_{};
  int cpu_ = -1;
};

// JSON for a suite's summary: the pinned CPU, or null.
inline nlohmann::json pinned_cpu_json(const PinToCurrentCpu& pin) {
  return pin.cpu() >= 0 ? nlohmann::json(pin.cpu()) : nlohmann::json(nullptr);
}

// Keeps a value alive so the optimiser cannot drop the computation that made it.
template <typename T>
inline void do_not_optimize(const T& value) {
  asm volatile("" : : "r,m"(value) : "memory");
}

}  // namespace ptz::bench
