// Constant-velocity Kalman filter in world azimuth/elevation.
//
// State x = [az, el, d az/dt, d el/dt] (rad, rad/s), driven by white acceleration noise of spectral
// density q (rad^2/s^3) on each axis: Q = q [[dt^3/3, dt^2/2], [dt^2/2, dt]] (Bar-Shalom, Li,
// Kirubarajan, "Estimation with Applications to Tracking and Navigation", 6.2.2). Azimuth
// innovations are wrapped to (-pi, pi], and the azimuth is kept wrapped.
#pragma once

#include <Eigen/Core>
#include <cmath>

#include "core/angles.hpp"

namespace ptz::tracking {

class AngularKalman {
 public:
  using State = Eigen::Matrix<double, 4, 1>;
  using Cov = Eigen::Matrix<double, 4, 4>;

  AngularKalman() = default;
  // Starts at a measured position with zero velocity of standard deviation velocity_sigma_rad_s.
  AngularKalman(const core::AzEl& z, double measurement_sigma_rad, double velocity_sigma_rad_s);

  void predict(double dt_s, double accel_psd);
  // Squared Mahalanobis distance of a measurement (2 dof) to the predicted measurement.
  double mahalanobis2(const core::AzEl& z, double measurement_sigma_rad) const;
  void update(const core::AzEl& z, double measurement_sigma_rad);

  const State& state() const { return x_; }
  const Cov& covariance() const { return p_; }
  core::AzEl position() const { return {x_(0), x_(1)}; }
  Eigen::Vector2d velocity_rad_s() const { return x_.tail<2>(); }
  // The rate as an angle on the sphere (rad/s), the azimuth rate scaled by cos(elevation) at `at`.
  double angular_speed_rad_s(const core::AzEl& at) const {
    return std::hypot(x_(2) * std::cos(at.elevation_rad), x_(3));
  }
  // Position extrapolated by dt (no state change).
  core::AzEl position_at(double dt_s) const;
  // Largest 1-sigma position uncertainty (rad).
  double position_sigma_rad() const;
  // z minus the predicted position, azimuth wrapped to (-pi, pi].
  Eigen::Vector2d innovation(const core::AzEl& z) const;

 private:
  State x_ = State::Zero();
  Cov p_ = Cov::Identity();
};

}  // namespace ptz::tracking
