// A fitted rig's errors against the simulator's truth beside the fit's own 1-sigmas
// (report.json rig_model_sigma): printed, and each error expected within 3 sigma, so that the
// report claims no more certainty than the session has (docs/calibration.md, "What the data
// determine").
#pragma once

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <initializer_list>
#include <nlohmann/json.hpp>
#include <optional>

namespace ptz::calibration {

struct ErrorAgainstSigma {
  const char* what;
  double error;
  // None: a figure rig_model_sigma gives no 1-sigma for (printed, not checked).
  std::optional<double> sigma;
  // The goal: printed as met / NOT MET, not asserted.
  std::optional<double> goal = std::nullopt;
};

inline void expect_errors_within_3_sigma(std::initializer_list<ErrorAgainstSigma> checks) {
  for (const ErrorAgainstSigma& c : checks) {
    char sigma[32] = "-", goal[48] = "";
    if (c.sigma) std::snprintf(sigma, sizeof sigma, "%.4f", *c.sigma);
    if (c.goal) {
      std::snprintf(goal, sizeof goal, "goal %-7g %s", *c.goal,
                    std::abs(c.error) <= *c.goal ? "met" : "NOT MET");
    }
    std::printf("%-42s error %10.4f  1-sigma %-8s %s\n", c.what, c.error, sigma, goal);
    if (c.sigma) {
      EXPECT_GT(*c.sigma, 0.0) << c.what;
      EXPECT_LE(std::abs(c.error), 3.0 * *c.sigma) << c.what;
    }
  }
}

// Euclidean norm of a JSON array of numbers (a per-axis sigma or error in mm).
inline double json_norm(const nlohmann::json& v) {
  double s2 = 0;
  for (const auto& x : v) s2 += x.get<double>() * x.get<double>();
  return std::sqrt(s2);
}

}  // namespace ptz::calibration
