// Camera and lens models. Camera frame: x right, y down, z forward (OpenCV). Pixel (0,0) is the
// centre of the top-left pixel. All directions are in the camera frame and need not be unit length
// on input; unproject returns unit directions.
//
// The distortion functions are templated on the scalar so that Ceres Jets can be passed through
// them (calibration/ fits these models).
#pragma once

#include <Eigen/Core>
#include <array>
#include <cmath>
#include <memory>
#include <optional>
#include <string>

namespace ptz::core {

struct Pinhole {
  double fx = 1.0, fy = 1.0;  // px
  double cx = 0.0, cy = 0.0;  // px
  double skew = 0.0;          // px; u = fx*x + skew*y + cx
};

// Brown-Conrady (OpenCV order k1, k2, p1, p2, k3) acting on normalised coordinates.
struct BrownConrady {
  double k1 = 0.0, k2 = 0.0, k3 = 0.0;  // radial
  double p1 = 0.0, p2 = 0.0;            // tangential
};

// Kannala-Brandt / equidistant fisheye: r_d = theta (1 + k1 t^2 + k2 t^4 + k3 t^6 + k4 t^8),
// theta = angle from the optical axis; for masters up to ~165 deg field of view.
struct KannalaBrandt {
  double k1 = 0.0, k2 = 0.0, k3 = 0.0, k4 = 0.0;
};

template <typename T>
void distort_brown_conrady(const BrownConrady& d, const T& x, const T& y, T* xd, T* yd) {
  const T r2 = x * x + y * y;
  const T radial = T(1.0) + r2 * (T(d.k1) + r2 * (T(d.k2) + r2 * T(d.k3)));
  *xd = x * radial + T(2.0 * d.p1) * x * y + T(d.p2) * (r2 + T(2.0) * x * x);
  *yd = y * radial + T(d.p1) * (r2 + T(2.0) * y * y) + T(2.0 * d.p2) * x * y;
}

// The same model with the coefficients as scalars of type T too, for estimators that fit them
// (Ceres cost functors): coeffs = {k1, k2, k3, p1, p2} (this file's order, not OpenCV's).
template <typename T>
void distort_brown_conrady(const T* coeffs, const T& x, const T& y, T* xd, T* yd) {
  const T r2 = x * x + y * y;
  const T radial = T(1.0) + r2 * (coeffs[0] + r2 * (coeffs[1] + r2 * coeffs[2]));
  const T two(2.0);
  *xd = x * radial + two * coeffs[3] * x * y + coeffs[4] * (r2 + two * x * x);
  *yd = y * radial + coeffs[3] * (r2 + two * y * y) + two * coeffs[4] * x * y;
}

// Pixel of a camera-frame point with every parameter of type T: intrinsics = {fx, fy, cx, cy,
// skew}, coeffs as above. Returns false (pixel untouched) when Z <= 0. No fold-over check: a
// fitter should check max_radius2() of the resulting BrownConradyCamera.
template <typename T>
bool project_brown_conrady(const T* intrinsics, const T* coeffs, const T* point_in_camera,
                           T* pixel) {
  if (!(point_in_camera[2] > T(0.0))) return false;
  const T x = point_in_camera[0] / point_in_camera[2];
  const T y = point_in_camera[1] / point_in_camera[2];
  T xd, yd;
  distort_brown_conrady(coeffs, x, y, &xd, &yd);
  pixel[0] = intrinsics[0] * xd + intrinsics[4] * yd + intrinsics[2];
  pixel[1] = intrinsics[1] * yd + intrinsics[3];
  return true;
}

// Jacobian of distort_brown_conrady with respect to (x, y), row-major: {dxd/dx, dxd/dy, dyd/dx,
// dyd/dy}. It is symmetric (dxd/dy == dyd/dx): the Brown-Conrady map is the gradient of a scalar
// potential, which is what makes the fold-over rule of BrownConradyCamera exact
// (docs/camera-models.md).
template <typename T>
void distort_brown_conrady_jacobian(const BrownConrady& d, const T& x, const T& y, T jac[4]) {
  const T r2 = x * x + y * y;
  const T radial = T(1.0) + r2 * (T(d.k1) + r2 * (T(d.k2) + r2 * T(d.k3)));
  const T dradial = T(d.k1) + r2 * (T(2.0 * d.k2) + r2 * T(3.0 * d.k3));  // d radial / d r2
  const T cross = T(2.0) * x * y * dradial + T(2.0 * d.p1) * x + T(2.0 * d.p2) * y;
  jac[0] = radial + T(2.0) * x * x * dradial + T(2.0 * d.p1) * y + T(6.0 * d.p2) * x;
  jac[1] = cross;
  jac[2] = cross;
  jac[3] = radial + T(2.0) * y * y * dradial + T(6.0 * d.p1) * y + T(2.0 * d.p2) * x;
}

// Pixel of normalised image coordinates (x, y) = (X/Z, Y/Z) after distortion.
template <typename T>
void apply_pinhole(const Pinhole& k, const T& xd, const T& yd, T* u, T* v) {
  *u = T(k.fx) * xd + T(k.skew) * yd + T(k.cx);
  *v = T(k.fy) * yd + T(k.cy);
}

// Kannala-Brandt distortion of a direction (X, Y, Z) in the camera frame (any length, not zero):
// normalised distorted coordinates (xd, yd) = r_d(theta) * (X, Y) / |(X, Y)|. Smooth through the
// optical axis (Jet-safe: no sqrt of zero is differentiated). No validity check: see
// KannalaBrandtCamera::project for the field limits.
template <typename T>
void distort_kannala_brandt(const KannalaBrandt& d, const T& X, const T& Y, const T& Z, T* xd,
                            T* yd) {
  using std::atan2;
  using std::sqrt;
  const T r2 = X * X + Y * Y;
  if (Z > T(0.0) && r2 <= T(1e-30) * Z * Z) {
    // On the axis: theta ~ r/Z, r_d ~ theta, so (xd, yd) ~ (X, Y) / Z.
    *xd = X / Z;
    *yd = Y / Z;
    return;
  }
  const T r = sqrt(r2);
  const T theta = atan2(r, Z);
  const T t2 = theta * theta;
  const T rd = theta * (T(1.0) + t2 * (T(d.k1) + t2 * (T(d.k2) + t2 * (T(d.k3) + t2 * T(d.k4)))));
  *xd = rd * X / r;
  *yd = rd * Y / r;
}

enum class UnprojectStatus {
  kOk,
  kNotInvertible,  // the distortion model folds over here: no unique direction
  kNoConvergence,  // the solver did not reach tolerance
  kInvalidInput,   // NaN / Inf pixel
};
const char* to_string(UnprojectStatus status);

struct UnprojectResult {
  Eigen::Vector3d dir_in_camera = Eigen::Vector3d::UnitZ();  // unit length when ok()
  UnprojectStatus status = UnprojectStatus::kInvalidInput;
  bool ok() const { return status == UnprojectStatus::kOk; }
};

// Centre of a width x height picture: pixel (0,0) is the centre of the top-left pixel.
inline Eigen::Vector2d picture_centre_px(int width, int height) {
  return {0.5 * (width - 1), 0.5 * (height - 1)};
}

// A calibrated camera: image size, projection and unprojection. Implementations are immutable
// value types; they are safe to share between threads.
class CameraModel {
 public:
  virtual ~CameraModel() = default;
  virtual int width() const = 0;
  virtual int height() const = 0;
  // Pixel of a direction in the camera frame; nullopt behind the camera, outside the valid field of
  // the model, or for non-finite input. The pixel may lie outside the image.
  virtual std::optional<Eigen::Vector2d> project(const Eigen::Vector3d& dir_in_camera) const = 0;
  // Unit direction of a pixel; a status other than kOk means the direction must not be used.
  virtual UnprojectResult unproject(const Eigen::Vector2d& pixel) const = 0;
  // Pinhole part (focal lengths and principal point) of the model.
  virtual const Pinhole& pinhole() const = 0;
  virtual std::unique_ptr<CameraModel> clone() const = 0;
};

// Pinhole with Brown-Conrady distortion.
class BrownConradyCamera final : public CameraModel {
 public:
  BrownConradyCamera(int width, int height, const Pinhole& pinhole, const BrownConrady& distortion);
  int width() const override { return width_; }
  int height() const override { return height_; }
  std::optional<Eigen::Vector2d> project(const Eigen::Vector3d& dir_in_camera) const override;
  UnprojectResult unproject(const Eigen::Vector2d& pixel) const override;
  const Pinhole& pinhole() const override { return pinhole_; }
  const BrownConrady& distortion() const { return distortion_; }
  std::unique_ptr<CameraModel> clone() const override;

  // r^2 = (X/Z)^2 + (Y/Z)^2 of the valid field: the largest disk around the axis on which the
  // distortion Jacobian is positive definite (radial map monotone, tangential terms not folding
  // it). project() rejects directions outside it; unproject() only returns directions inside it.
  double max_radius2() const { return max_radius2_; }
  // The constructor throws std::invalid_argument for a non-positive size, a non-finite or
  // non-positive focal length, or non-finite coefficients.

 private:
  // Initial guess for unproject: r / r_d of the radial part, tabulated uniformly in r_d^2.
  static constexpr int kGuessTableSize = 256;

  int width_, height_;
  Pinhole pinhole_;
  BrownConrady distortion_;
  double max_radius2_;  // r^2 beyond which the model folds over (see max_radius2())
  double inv_fx_ = 1.0, inv_fy_ = 1.0;
  double tolerance2_ = 0.0;         // squared normalised residual that counts as converged
  double unreachable_rho_d_ = 0.0;  // r_d^2 beyond which no valid direction can reach (bound)
  double guess_rho_d_max_ = 0.0;    // r_d^2 covered by the guess table
  double guess_scale_ = 0.0;        // kGuessTableSize / guess_rho_d_max_
  double guess_r_end_ = 0.0;        // undistorted radius at the end of the table
  std::array<double, kGuessTableSize + 2> guess_ratio_{};
};

// Wide-angle camera with Kannala-Brandt distortion.
class KannalaBrandtCamera final : public CameraModel {
 public:
  KannalaBrandtCamera(int width, int height, const Pinhole& pinhole,
                      const KannalaBrandt& distortion);
  int width() const override { return width_; }
  int height() const override { return height_; }
  std::optional<Eigen::Vector2d> project(const Eigen::Vector3d& dir_in_camera) const override;
  UnprojectResult unproject(const Eigen::Vector2d& pixel) const override;
  const Pinhole& pinhole() const override { return pinhole_; }
  const KannalaBrandt& distortion() const { return distortion_; }
  std::unique_ptr<CameraModel> clone() const override;

  // Valid field: angles from the axis below max_theta() (the first stationary point of r_d(theta),
  // and never beyond pi/2: directions with Z <= 0 are behind the camera for this class too).
  double max_theta() const { return max_theta_; }
  // The constructor throws std::invalid_argument like BrownConradyCamera's.

 private:
  static constexpr int kGuessTableSize = 256;

  int width_, height_;
  Pinhole pinhole_;
  KannalaBrandt distortion_;
  double max_theta_;  // largest angle from the axis where r_d(theta) is still increasing
  double inv_fx_ = 1.0, inv_fy_ = 1.0;
  double tolerance_ = 0.0;    // normalised residual in r_d that counts as converged
  double max_rd_ = 0.0;       // r_d(max_theta_)
  double guess_scale_ = 0.0;  // kGuessTableSize / max_rd_
  std::array<double, kGuessTableSize + 2> guess_theta_{};  // theta at uniform r_d nodes
};

}  // namespace ptz::core
