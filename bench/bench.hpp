// ptztrack-bench suite registry. Each suite lives in its own suite_<name>.cpp and registers itself
// with PTZ_BENCH_SUITE. A suite prints nothing on stdout itself: it returns its JSON object and the
// speed-against-error points that `./ptz bench` plots.
#pragma once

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

// Keeps a value alive so the optimiser cannot drop the computation that made it.
template <typename T>
inline void do_not_optimize(const T& value) {
  asm volatile("" : : "r,m"(value) : "memory");
}

}  // namespace ptz::bench
