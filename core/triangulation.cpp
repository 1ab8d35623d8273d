#include "core/triangulation.hpp"

#include <Eigen/Dense>
#include <algorithm>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif
#if defined(__GNUC__) && defined(__x86_64__)
#include <immintrin.h>
#endif
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>

#if defined(__GNUC__) && !defined(__clang__)
// GCC's -O2 vectoriser pairs the fast path's scalars into vectors and moves the lanes back out
// through the stack (store-to-load forwarding on the dependency chain): off for those functions.
#define PTZ_NO_SLP __attribute__((optimize("no-tree-vectorize")))
#else
#define PTZ_NO_SLP
#endif
#if defined(__GNUC__)
#define PTZ_FLATTEN __attribute__((flatten))
#define PTZ_NOINLINE __attribute__((noinline))
#else
#define PTZ_FLATTEN
#define PTZ_NOINLINE
#endif

namespace ptz::core {
namespace {

template <typename T>
using Vec3 = Eigen::Matrix<T, 3, 1>;
template <typename T>
using Mat3 = Eigen::Matrix<T, 3, 3>;

// Square root without the errno bookkeeping that makes -O2 code call libm (inputs here are
// never negative: sums of squares).
inline double sqrt_nonneg(double x) {
#if defined(__SSE2__)
  return _mm_cvtsd_f64(_mm_sqrt_sd(_mm_setzero_pd(), _mm_set_sd(x)));
#else
  return std::sqrt(x);
#endif
}
inline float sqrt_nonneg(float x) {
#if defined(__SSE2__)
  return _mm_cvtss_f32(_mm_sqrt_ss(_mm_set_ss(x)));
#else
  return std::sqrt(x);
#endif
}
template <typename T>
T norm(const Vec3<T>& v) {
  return sqrt_nonneg(v.squaredNorm());
}

// Finite origin, direction and sigma (x - x is 0 exactly for finite x, NaN for NaN/Inf: one
// branch instead of fourteen), sigma >= 0 and a non-zero direction.
template <typename T>
bool ray_ok(const RayT<T>& r) {
  const T zero =
      (r.origin - r.origin).sum() + (r.direction - r.direction).sum() + (r.sigma_rad - r.sigma_rad);
  return zero == T(0) && r.sigma_rad >= T(0) && r.direction.squaredNorm() > T(0);
}

// Unit vector perpendicular to v (v unit): crossed with the axis least aligned with v.
template <typename T>
Vec3<T> any_perpendicular(const Vec3<T>& v) {
  const Vec3<T> a = v.cwiseAbs();
  Vec3<T> axis = Vec3<T>::Zero();
  if (a.x() <= a.y() && a.x() <= a.z())
    axis.x() = T(1);
  else if (a.y() <= a.z())
    axis.y() = T(1);
  else
    axis.z() = T(1);
  return v.cross(axis).normalized();
}

// sigma^2 * J P J^T with P = I - v v^T (noise in the plane perpendicular to the unit ray v).
template <typename T>
Mat3<T> tangent_covariance(const Mat3<T>& j, const Vec3<T>& v, T sigma) {
  const Mat3<T> jp = j - (j * v) * v.transpose();
  return (sigma * sigma) * (jp * jp.transpose());
}

// Linear homogeneous DLT point (in the frame centred at ray a) from unit directions v0, v1 and
// the baseline t = origin_b - origin_a: two rows e.(x - o) = 0 per ray, e perpendicular to it.
template <typename T>
PTZ_NOINLINE Vec3<T> dlt_point(const Vec3<T>& v0, const Vec3<T>& v1, const Vec3<T>& t) {
  // Scale the baseline to unit length so the homogeneous system is well conditioned.
  const T scale = t.norm();
  const Vec3<T> o1 = t / scale;
  Eigen::Matrix<T, 4, 4> a;
  const Vec3<T> e00 = any_perpendicular(v0), e01 = v0.cross(e00);
  const Vec3<T> e10 = any_perpendicular(v1), e11 = v1.cross(e10);
  a.row(0) << e00.transpose(), T(0);
  a.row(1) << e01.transpose(), T(0);
  a.row(2) << e10.transpose(), -e10.dot(o1);
  a.row(3) << e11.transpose(), -e11.dot(o1);
  const Eigen::JacobiSVD<Eigen::Matrix<T, 4, 4>> svd(a, Eigen::ComputeFullV);
  const Eigen::Matrix<T, 4, 1> x = svd.matrixV().col(3);
  return (scale / x(3)) * x.template head<3>();
}

// Central-difference first-order covariance of fn(v0, v1, t) for tangent noise on v0 and v1.
template <typename T, typename Fn>
PTZ_NOINLINE Mat3<T> numeric_covariance(Fn&& fn, const Vec3<T>& v0, const Vec3<T>& v1,
                                        const Vec3<T>& t, T sigma0, T sigma1, T step) {
  Mat3<T> cov = Mat3<T>::Zero();
  for (int ray = 0; ray < 2; ++ray) {
    const Vec3<T>& v = ray == 0 ? v0 : v1;
    const T sigma = ray == 0 ? sigma0 : sigma1;
    const Vec3<T> e0 = any_perpendicular(v), e1 = v.cross(e0);
    for (const Vec3<T>& e : {e0, e1}) {
      const Vec3<T> vp = (v + step * e).normalized(), vm = (v - step * e).normalized();
      const Vec3<T> dp = ray == 0 ? fn(vp, v1, t) : fn(v0, vp, t);
      const Vec3<T> dm = ray == 0 ? fn(vm, v1, t) : fn(v0, vm, t);
      // atan(step) is the angle actually applied.
      const Vec3<T> col = (dp - dm) / (T(2) * std::atan(step));
      cov += (sigma * sigma) * col * col.transpose();
    }
  }
  return cov;
}

// Unit vector; skips the division when v is unit already (the documented input).
template <typename T>
Vec3<T> unit(const Vec3<T>& v) {
  const T n2 = v.squaredNorm();
  if (std::abs(n2 - T(1)) <= T(4) * std::numeric_limits<T>::epsilon()) return v;
  return v / sqrt_nonneg(n2);
}

template <typename T>
void finish_range(const Vec3<T>& point_in_a, TriangulationT<T>* r) {
  r->range_m = point_in_a.norm();
  if (r->range_m > T(0)) {
    const Vec3<T> u = point_in_a / r->range_m;
    r->range_sigma_m = std::sqrt(std::max(T(0), u.dot(r->covariance * u)));
  }
}

// Symmetric rank-4 sum C = w0 w0^T + w1 w1^T + w2 w2^T + w3 w3^T (6 unique entries), and
// sqrt(sum (u.w_k)^2) = sqrt(u^T C u) for the range direction u.
template <typename T>
inline void sum_outer4(const Vec3<T>& w0, const Vec3<T>& w1, const Vec3<T>& w2, const Vec3<T>& w3,
                       const Vec3<T>& u, TriangulationT<T>* r) {
  Mat3<T>& cv = r->covariance;
  for (int i = 0; i < 3; ++i) {
    for (int j = i; j < 3; ++j) {
      const T v = w0[i] * w0[j] + w1[i] * w1[j] + w2[i] * w2[j] + w3[i] * w3[j];
      cv(i, j) = v;
      cv(j, i) = v;
    }
  }
  const T p0 = u.dot(w0), p1 = u.dot(w1), p2 = u.dot(w2), p3 = u.dot(w3);
  r->range_sigma_m = sqrt_nonneg(p0 * p0 + p1 * p1 + p2 * p2 + p3 * p3);
}

// First-order covariance of Mid2 in closed form (docs/geometry.md, "Covariance"). With
// x = (l0 v0 + t + l1 v1) / 2, a tangent perturbation e of ray i moves x by
// J_i e = (l_i e + v0 (g_i.e) + v1 (h_i.e)) / 2, g_i = d l0 / d v_i, h_i = d l1 / d v_i. On the
// tangent bases {c_hat, e0 = v0 x c_hat} (ray a) and {c_hat, e1 = v1 x c_hat} (ray b) every dot
// product g_i.e, h_i.e reduces to scalars (vector identities; derivation in docs/geometry.md):
//   g0.c_hat = 0,   g0.e0 = -l0 k / |c|,   h0.c_hat = -(t.c_hat)(t.v0) / (l1 |c|^2),
//   h0.e0 = -((t.e0)(t.v0) / (l1 |c|) + l1 k) / |c|,
//   h1.c_hat = 0,   h1.e1 = l1 k / |c|,    g1.c_hat = -(t.c_hat)(t.v1) / (l0 |c|^2),
//   g1.e1 = (l0 k - (t.e1)(t.v1) / (l0 |c|)) / |c|,     k = v0.v1,
// with t.e0 = u_num / |c| and t.e1 = s_num / |c| (the signed closest-point numerators), so no
// Jacobian matrix is formed. Inputs are triangulate()'s intermediates (frame centred at ray a);
// l0, l1 > 0 (the result is valid).
template <typename T>
inline void mid2_covariance(const Vec3<T>& v0, const Vec3<T>& v1, const Vec3<T>& t,
                            const Vec3<T>& c, T inv_cn, T d, T l0, T l1, T s_num, T u_num,
                            const Vec3<T>& x, T sa, T sb, TriangulationT<T>* r) {
  const Vec3<T> c_hat = c * inv_cn;
  const Vec3<T> e0 = v0.cross(c_hat), e1 = v1.cross(c_hat);
  const T tc = t.dot(c_hat), tv0 = t.dot(v0), tv1 = t.dot(v1);
  const T inv_l0 = T(1) / l0, inv_l1 = T(1) / l1;
  const T te0 = u_num * inv_cn, te1 = s_num * inv_cn;
  const T inv_c2 = inv_cn * inv_cn;
  const T h0c = -tc * tv0 * inv_l1 * inv_c2;
  const T g0e = -l0 * d * inv_cn;
  const T h0e = -(te0 * tv0 * inv_l1 * inv_cn + l1 * d) * inv_cn;
  const T g1c = -tc * tv1 * inv_l0 * inv_c2;
  const T g1e = (l0 * d - te1 * tv1 * inv_l0 * inv_cn) * inv_cn;
  const T h1e = l1 * d * inv_cn;
  const T ha = T(0.5) * sa, hb = T(0.5) * sb;
  const Vec3<T> w00 = ha * (l0 * c_hat + h0c * v1);
  const Vec3<T> w01 = ha * (l0 * e0 + g0e * v0 + h0e * v1);
  const Vec3<T> w10 = hb * (l1 * c_hat + g1c * v0);
  const Vec3<T> w11 = hb * (l1 * e1 + g1e * v0 + h1e * v1);
  sum_outer4(w00, w01, w10, w11, Vec3<T>(x / r->range_m), r);
}

// First-order covariance of the classic midpoint, out of line (not the default method).
template <typename T>
PTZ_NOINLINE void midpoint_covariance(const Vec3<T>& v0, const Vec3<T>& v1, const Vec3<T>& t,
                                      const Vec3<T>& c, T cn, T inv_c2, T d, T lambda0, T lambda1,
                                      const Vec3<T>& x, T sa, T sb, TriangulationT<T>* r) {
  // Same form as Mid2: J_i e = (l_i e + v0 (g_i.e) + v1 (h_i.e)) / 2 (docs/geometry.md), with
  // l0 = (v0.t - k v1.t) / D, l1 = (k v0.t - v1.t) / D, k = v0.v1, D = 1 - k^2 = |c|^2.
  const T inv_cn = T(1) / cn;
  const Vec3<T> c_hat = c * inv_cn;
  const T v0t = v0.dot(t), v1t = v1.dot(t);
  const Vec3<T> g0 = (t - v1t * v1 + T(2) * d * lambda0 * v1) * inv_c2;
  const Vec3<T> h0 = (v0t * v1 + d * t + T(2) * d * lambda1 * v1) * inv_c2;
  const Vec3<T> g1 = (-v1t * v0 - d * t + T(2) * d * lambda0 * v0) * inv_c2;
  const Vec3<T> h1 = (v0t * v0 - t + T(2) * d * lambda1 * v0) * inv_c2;
  const Vec3<T> e01 = v0.cross(c_hat), e11 = v1.cross(c_hat);
  const Vec3<T> w00 = sa * T(0.5) * (lambda0 * c_hat + v0 * g0.dot(c_hat) + v1 * h0.dot(c_hat));
  const Vec3<T> w01 = sa * T(0.5) * (lambda0 * e01 + v0 * g0.dot(e01) + v1 * h0.dot(e01));
  const Vec3<T> w10 = sb * T(0.5) * (lambda1 * c_hat + v0 * g1.dot(c_hat) + v1 * h1.dot(c_hat));
  const Vec3<T> w11 = sb * T(0.5) * (lambda1 * e11 + v0 * g1.dot(e11) + v1 * h1.dot(e11));
  sum_outer4(w00, w01, w10, w11, Vec3<T>(x / r->range_m), r);
}

}  // namespace

const char* to_string(TriangulationStatus status) {
  switch (status) {
    case TriangulationStatus::kValid:
      return "valid";
    case TriangulationStatus::kBehindCamera:
      return "behind a camera (cheirality): the rays meet behind a ray origin";
    case TriangulationStatus::kLowParallax:
      return "parallax below threshold (noise or numerical precision)";
    case TriangulationStatus::kParallel:
      return "rays parallel: no intersection";
    case TriangulationStatus::kGrazing:
      return "ray grazes the plane: angle below threshold";
    case TriangulationStatus::kInvalidInput:
      return "invalid input (NaN/Inf, zero direction, negative sigma or coincident origins)";
  }
  return "unknown";
}

const char* to_string(TriangulationMethod method) {
  switch (method) {
    case TriangulationMethod::kMid2:
      return "mid2";
    case TriangulationMethod::kMidpoint:
      return "midpoint";
    case TriangulationMethod::kDlt:
      return "dlt";
  }
  return "unknown";
}

void TriangulationOptions::check() const {
  if (!(min_parallax_rad >= 0.0) || !std::isfinite(min_parallax_rad)) {
    throw std::invalid_argument("TriangulationOptions.min_parallax_rad must be finite and >= 0");
  }
  if (!(min_parallax_sigmas >= 0.0) || !std::isfinite(min_parallax_sigmas)) {
    throw std::invalid_argument("TriangulationOptions.min_parallax_sigmas must be finite and >= 0");
  }
  if (method != TriangulationMethod::kMid2 && method != TriangulationMethod::kMidpoint &&
      method != TriangulationMethod::kDlt) {
    throw std::invalid_argument("TriangulationOptions.method is not a known method");
  }
}

void RayPlaneOptions::check() const {
  if (!(min_grazing_rad >= 0.0) || !(min_grazing_rad < 1.5707963267948966)) {
    throw std::invalid_argument("RayPlaneOptions.min_grazing_rad must be in [0, pi/2)");
  }
}

// The one implementation, inlined into triangulate() and triangulate_batch().
template <typename T>
inline TriangulationT<T> triangulate_impl(const RayT<T>& ray_a, const RayT<T>& ray_b,
                                          const TriangulationOptions& options) {
  TriangulationT<T> r;
  if (!ray_ok(ray_a) || !ray_ok(ray_b)) return r;  // kInvalidInput
  // Frame centred at ray a's origin.
  const Vec3<T> t = ray_b.origin - ray_a.origin;
  const T t2 = t.squaredNorm();
  if (!(t2 > T(0)) || !std::isfinite(t2)) return r;  // coincident origins (or overflow)
  const Vec3<T> v0 = unit(ray_a.direction);
  const Vec3<T> v1 = unit(ray_b.direction);
  const Vec3<T> c = v0.cross(v1);
  const T c2 = c.squaredNorm();
  const T d = v0.dot(v1);
  const T eps = std::numeric_limits<T>::epsilon();
  // cn = sin(parallax) is off the critical path: the depths below use 1 / c2 directly.
  const T cn = sqrt_nonneg(c2);
  r.sin_parallax = cn;
  r.cos_parallax = d;
  if (!(c2 > T(kParallelEps * kParallelEps) * eps * eps)) {
    r.status = TriangulationStatus::kParallel;
    return r;
  }
  const T inv_c2 = T(1) / c2;
  // Signed depths of the closest points of the two lines are s = (t x v1).c / |c|^2 and
  // u = (t x v0).c / |c|^2: negative means behind that origin.
  const Vec3<T> t_x_v1 = t.cross(v1), t_x_v0 = t.cross(v0);
  const T s_num = t_x_v1.dot(c), u_num = t_x_v0.dot(c);

  Vec3<T> x = Vec3<T>::Zero();  // point in the frame centred at ray a
  T lambda0 = T(0), lambda1 = T(0);
  switch (options.method) {
    case TriangulationMethod::kMid2:
      // Depths by the law of sines (Lee & Civera 2019, Mid2), always >= 0: the signs of s and u
      // decide cheirality.
      lambda0 = sqrt_nonneg(t_x_v1.squaredNorm() * inv_c2);
      lambda1 = sqrt_nonneg(t_x_v0.squaredNorm() * inv_c2);
      x = T(0.5) * (lambda0 * v0 + t + lambda1 * v1);
      break;
    case TriangulationMethod::kMidpoint:
      lambda0 = s_num * inv_c2;
      lambda1 = u_num * inv_c2;
      x = T(0.5) * (lambda0 * v0 + t + lambda1 * v1);
      break;
    case TriangulationMethod::kDlt:
      x = dlt_point(v0, v1, t);
      break;
  }
  r.point = ray_a.origin + x;
  if (options.method == TriangulationMethod::kDlt && !x.allFinite()) {
    r.status = TriangulationStatus::kParallel;  // the DLT's homogeneous w vanished
    return r;
  }
  if (!(s_num > T(0)) || !(u_num > T(0)) || !(x.dot(v0) > T(0)) || !((x - t).dot(v1) > T(0))) {
    r.status = TriangulationStatus::kBehindCamera;
    return r;
  }
  // Parallax threshold on tan(parallax) = cn / d, compared squared (no transcendental call).
  const double sigma_p2 = double(ray_a.sigma_rad) * double(ray_a.sigma_rad) +
                          double(ray_b.sigma_rad) * double(ray_b.sigma_rad);
  const double tan_min2 =
      std::max(options.min_parallax_rad * options.min_parallax_rad,
               options.min_parallax_sigmas * options.min_parallax_sigmas * sigma_p2);
  if (!(c2 >= T(kPrecisionParallaxEps * kPrecisionParallaxEps) * eps * eps) ||
      (d > T(0) && double(c2) < double(d * d) * tan_min2)) {
    r.status = TriangulationStatus::kLowParallax;
    return r;
  }
  r.status = TriangulationStatus::kValid;
  r.range_m = norm(x);
  if (!options.compute_covariance) return r;

  const T sa = ray_a.sigma_rad, sb = ray_b.sigma_rad;
  if (options.method == TriangulationMethod::kDlt) {
    // Numeric: the oracle needs no hand derivation. Step well inside the linear regime.
    const T step = std::max(T(1e-4) * std::atan2(cn, d), std::sqrt(eps));
    r.covariance = numeric_covariance<T>(
        [](const Vec3<T>& a, const Vec3<T>& b, const Vec3<T>& tt) { return dlt_point(a, b, tt); },
        v0, v1, t, sa, sb, step);
    finish_range(x, &r);
    return r;
  }
  if (options.method == TriangulationMethod::kMid2) {
    mid2_covariance(v0, v1, t, c, T(1) / cn, d, lambda0, lambda1, s_num, u_num, x, sa, sb, &r);
  } else {
    midpoint_covariance(v0, v1, t, c, cn, inv_c2, d, lambda0, lambda1, x, sa, sb, &r);
  }
  return r;
}

// ---------------------------------------------------------------------------------------------
// Mid2 in double: the default method's fast path (docs/geometry.md, "Fast path"). The same
// quantities as triangulate_impl() + mid2_covariance(), with the work cut to what the result
// needs:
//  - divides and square roots: 1/|c|^2 and |c| together with one packed square root and one
//    packed reciprocal of |t x b|^2, |t x a|^2 (1/|c| = |c| / |c|^2, 1/|t x a| = |t x a| /
//    |t x a|^2); one divide 1/|x|^2 and one packed square root for the range and its sigma
//    (sigma_r^2 = sum (x.w)^2 / |x|^2, so u = x / r is never formed);
//  - every covariance coefficient in q = 1/|c|^2 and the depths' norms (no 1/|c|), and x.a, x.b,
//    |x|^2 expanded in the depths, so nothing waits for x itself;
//  - the tangent basis identities e0 = v0 x c_hat = (k v0 - v1) / |c| and e1 = v1 x c_hat =
//    (v0 - k v1) / |c| (unit v0, v1): with g0.e0 = -l0 k / |c| and h1.e1 = l1 k / |c| the v0 part
//    of w01 and the v1 part of w11 cancel exactly, so w01 = alpha v1 and w11 = beta v0 and the
//    covariance is w00 w00^T + w10 w10^T + alpha^2 v1 v1^T + beta^2 v0 v0^T (its columns as
//    four-lane vectors).
// Compiled three times: AVX-512VL (for its 32 registers), AVX2+FMA (chosen at run time) and the
// baseline ISA.
namespace {
#if defined(__SSE2__)
#define PTZ_TRIANGULATION_FAST_MID2 1

// Four doubles (GCC/clang vector extension: lowered to two SSE2 halves without AVX). Passed by
// reference only (by value it would change the ABI between AVX and non-AVX code).
typedef double V4d __attribute__((vector_size(32)));

// (sqrt(a), sqrt(b)) with one packed instruction (a, b >= 0).
inline void sqrt2(double a, double b, double* ra, double* rb) {
  const __m128d v = _mm_sqrt_pd(_mm_set_pd(b, a));
  *ra = _mm_cvtsd_f64(v);
  *rb = _mm_cvtsd_f64(_mm_unpackhi_pd(v, v));
}
// (1/a, 1/b) with one packed instruction.
inline void recip2(double a, double b, double* ra, double* rb) {
  const __m128d v = _mm_div_pd(_mm_set1_pd(1.0), _mm_set_pd(b, a));
  *ra = _mm_cvtsd_f64(v);
  *rb = _mm_cvtsd_f64(_mm_unpackhi_pd(v, v));
}

// Writes the result into *r, which holds a default-constructed TriangulationT (NaN point, zero
// covariance) on entry. Statuses are decided by the same tests, in the same order, as in
// triangulate_impl(). Plain scalars, arranged for a short dependency chain (docs/geometry.md,
// "Fast path"): Eigen's small temporaries spilled through the stack here.
__attribute__((always_inline)) inline void mid2_fast(const Ray& ray_a, const Ray& ray_b,
                                                     const TriangulationOptions& options,
                                                     Triangulation* r) {
  constexpr double kEps = std::numeric_limits<double>::epsilon();
  constexpr double kInf = std::numeric_limits<double>::infinity();
  constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  const double oax = ray_a.origin.x(), oay = ray_a.origin.y(), oaz = ray_a.origin.z();
  const double obx = ray_b.origin.x(), oby = ray_b.origin.y(), obz = ray_b.origin.z();
  double ax = ray_a.direction.x(), ay = ray_a.direction.y(), az = ray_a.direction.z();
  double bx = ray_b.direction.x(), by = ray_b.direction.y(), bz = ray_b.direction.z();
  const double sa = ray_a.sigma_rad, sb = ray_b.sigma_rad;
  // ray_ok() of both rays and finite, non-coincident origins as one test: |t|^2 is finite
  // exactly when both origins are (Inf - Inf is NaN), |a|^2 when a is; NaN fails every compare.
  const double na2 = ax * ax + ay * ay + az * az, nb2 = bx * bx + by * by + bz * bz;
  const double tx = obx - oax, ty = oby - oay, tz = obz - oaz;
  const double tt = tx * tx + ty * ty + tz * tz;
  if (!((tt > 0.0) & (tt < kInf) & (na2 > 0.0) & (na2 < kInf) & (nb2 > 0.0) & (nb2 < kInf) &
        (sa >= 0.0) & (sa < kInf) & (sb >= 0.0) & (sb < kInf))) {
    return;  // kInvalidInput
  }
  // unit(): directions within 4 eps of unit length are used as they are.
  const bool a_unit = std::abs(na2 - 1.0) <= 4.0 * kEps, b_unit = std::abs(nb2 - 1.0) <= 4.0 * kEps;
  if (!(a_unit & b_unit)) {
    if (!a_unit) {
      const double n = sqrt_nonneg(na2);
      ax /= n, ay /= n, az /= n;
    }
    if (!b_unit) {
      const double n = sqrt_nonneg(nb2);
      bx /= n, by /= n, bz /= n;
    }
  }
  // c = a x b: |c| = sin(parallax), k = cos(parallax).
  const double cx = ay * bz - az * by, cy = az * bx - ax * bz, cz = ax * by - ay * bx;
  const double cc = cx * cx + cy * cy + cz * cz;
  const double k = ax * bx + ay * by + az * bz;
  const double cn = sqrt_nonneg(cc);
  r->sin_parallax = cn;
  r->cos_parallax = k;
  if (!(cc > kParallelEps * kParallelEps * kEps * kEps)) {
    r->status = TriangulationStatus::kParallel;
    return;
  }
  // |t x b| / |c|, |t x a| / |c| are the Mid2 depths (law of sines); (t x b).c, (t x a).c are
  // the signed closest-point numerators (cheirality). For unit a, b by Lagrange's identity:
  // |t x b|^2 = |t|^2 - (t.b)^2, (t x b).c = t.a - k t.b, (t x a).c = k t.a - t.b (18 multiplies
  // fewer than the cross products). Where t lies within ~14.5 deg of a ray (near the epipole)
  // the differences cancel, and the cross products are used instead.
  const double tv0 = tx * ax + ty * ay + tz * az, tv1 = tx * bx + ty * by + tz * bz;
  double s_num = tv0 - k * tv1, u_num = k * tv0 - tv1;
  double m1 = tt - tv1 * tv1, m0 = tt - tv0 * tv0;
  constexpr double kNoCancellation = 1.0 / 16.0;  // sin^2 of the angle between t and a ray
  if (!((m1 >= kNoCancellation * tt) & (m0 >= kNoCancellation * tt))) [[unlikely]] {
    const double pbx = ty * bz - tz * by, pby = tz * bx - tx * bz, pbz = tx * by - ty * bx;
    const double pax = ty * az - tz * ay, pay = tz * ax - tx * az, paz = tx * ay - ty * ax;
    s_num = pbx * cx + pby * cy + pbz * cz, u_num = pax * cx + pay * cy + paz * cz;
    m1 = pbx * pbx + pby * pby + pbz * pbz, m0 = pax * pax + pay * pay + paz * paz;
  }
  const double tc = tx * cx + ty * cy + tz * cz;
  // One divide for 1/|c|^2 and one packed square root and one packed divide for |t x b|,
  // |t x a| and their reciprocal squares start together; everything below that waits for them
  // is written as (terms known before) + (terms known before) * (the new value).
  const double q = 1.0 / cc;
  double n1, n0, i1, i0;  // |t x b|, |t x a|, 1/|t x b|^2, 1/|t x a|^2
  sqrt2(m1, m0, &n1, &n0);
  recip2(m1, m0, &i1, &i0);
  const double hq = 0.5 * q;
  const double zh = cn * hq;  // 1 / (2 |c|)
  // x = (l0 a + t + l1 b) / 2 = (n1 a + n0 b) zh + t / 2 (frame centred at ray a), and its dot
  // products with a and b from the depths (no wait for x itself).
  const double k0 = n1 + n0 * k, k1 = n1 * k + n0;
  const double xv0 = zh * k0 + 0.5 * tv0, xv1 = zh * k1 + 0.5 * tv1;
  const double zn1 = zh * n1, zn0 = zh * n0;
  double* point = r->point.data();
  point[0] = ((oax + 0.5 * tx) + zn1 * ax) + zn0 * bx;
  point[1] = ((oay + 0.5 * ty) + zn1 * ay) + zn0 * by;
  point[2] = ((oaz + 0.5 * tz) + zn1 * az) + zn0 * bz;
  // Behind a camera, else low parallax, else valid: decided without a branch (in noisy
  // low-parallax cases the outcome is a coin toss per call, and a mispredicted early return
  // cost more than the work it saved); an invalid result gets NaN range and range sigma
  // (`poison`) and a zero covariance (`keep`).
  const bool in_front = (s_num > 0.0) & (u_num > 0.0) & (xv0 > 0.0) & (zh * k1 - 0.5 * tv1 > 0.0);
  const double tan_min2 =
      std::max(options.min_parallax_rad * options.min_parallax_rad,
               options.min_parallax_sigmas * options.min_parallax_sigmas * (sa * sa + sb * sb));
  const bool resolvable = cc >= kPrecisionParallaxEps * kPrecisionParallaxEps * kEps * kEps;
  const bool low = (!resolvable) | ((k > 0.0) & (cc < k * k * tan_min2));
  static_assert(static_cast<int>(TriangulationStatus::kValid) == 0 &&
                static_cast<int>(TriangulationStatus::kBehindCamera) == 1 &&
                static_cast<int>(TriangulationStatus::kLowParallax) == 2);
  r->status = static_cast<TriangulationStatus>(static_cast<int>(!in_front) |
                                               (static_cast<int>(in_front & low) << 1));
  const std::uint64_t keep = std::uint64_t{0} - static_cast<std::uint64_t>(in_front & !low);
  const double poison = std::bit_cast<double>(~keep & std::bit_cast<std::uint64_t>(kNaN));
  // |x|^2 expanded in the depths (zh^2 = q / 4, |n1 a + n0 b|^2 = m1 + m0 + 2 n0 n1 k):
  // (q (m1 + m0) + |t|^2) / 4 + (q k / 2) n0 n1 + zh (n1 t.a + n0 t.b).
  const double r2 =
      (0.25 * (q * (m1 + m0) + tt) + (hq * k * n0) * n1) + ((zh * tv0) * n1 + (zh * tv1) * n0);
  if (!options.compute_covariance) {
    r->range_m = sqrt_nonneg(r2) + poison;
    return;
  }
  // Covariance: C = w00 w00^T + w10 w10^T + alpha^2 b b^T + beta^2 a a^T, every coefficient
  // carrying q = 1/|c|^2 and the depths' reciprocals as 1/|t x a| = |t x a| / |t x a|^2; no
  // 1/|c| appears.
  //   k00c = (sa/2) q n1,  k00v = -(sa/2) q (t.c)(t.a) / n0,  w00 = k00c c + k00v b
  //   k10c = (sb/2) q n0,  k10v = -(sb/2) q (t.c)(t.b) / n1,  w10 = k10c c + k10v a
  //   alpha = -(sa/2) q (u_num (t.a) / n0 + n1 + n0 k),  beta = (sb/2) q (n0 + n1 k - s_num (t.b) /
  //   n1)
  // each as (known) * n + (known) * n' (1/n = n / n^2 with 1/n^2 known before n).
  const double haq = 0.5 * sa * q, hbq = 0.5 * sb * q;
  const double k00c = haq * n1, k10c = hbq * n0;
  const double k00v = (-haq * tc * tv0 * i0) * n0, k10v = (-hbq * tc * tv1 * i1) * n1;
  const double alpha = (-haq * (u_num * tv0 * i0 + k)) * n0 - haq * n1;
  const double beta = (hbq * (k - s_num * tv1 * i1)) * n1 + hbq * n0;
  // Columns of C = sum_k w_k w_k^T as four-lane vectors (x, y, z, 0): 18 multiply-adds instead
  // of 42 scalar ones (the FMA pipes are this function's throughput limit); lane 3 stays 0.
  const V4d va = {ax, ay, az, 0.0}, vb = {bx, by, bz, 0.0}, vc = {cx, cy, cz, 0.0};
  const V4d w00 = k00c * vc + k00v * vb, w10 = k10c * vc + k10v * va;
  const V4d w01 = alpha * vb, w11 = beta * va;
  typedef std::int64_t V4i __attribute__((vector_size(32)));
  const V4i keep4 = V4i{} + static_cast<std::int64_t>(keep);
  const V4d col_x = (V4d)((V4i)(w00 * w00[0] + w10 * w10[0] + w01 * w01[0] + w11 * w11[0]) & keep4);
  const V4d col_y = (V4d)((V4i)(w00 * w00[1] + w10 * w10[1] + w01 * w01[1] + w11 * w11[1]) & keep4);
  const V4d col_z = (V4d)((V4i)(w00 * w00[2] + w10 * w10[2] + w01 * w01[2] + w11 * w11[2]) & keep4);
  // Column-major 3x3: each four-lane store's zero lane is overwritten by the next column.
  double* cov = r->covariance.data();
  std::memcpy(cov, &col_x, sizeof(col_x));
  std::memcpy(cov + 3, &col_y, sizeof(col_y));
  cov[6] = col_z[0], cov[7] = col_z[1], cov[8] = col_z[2];
  // Range sigma^2 = sum_k (x.w_k)^2 / |x|^2 (u = x / |x| never formed); x.c = t.c / 2,
  // x.w01 = alpha x.b, x.w11 = beta x.a.
  const double xc = 0.5 * tc;
  const double p0 = k00c * xc + k00v * xv1, p1 = alpha * xv1;
  const double p2 = k10c * xc + k10v * xv0, p3 = beta * xv0;
  const double inv_r2 = 1.0 / r2;
  double range, range_sigma;
  sqrt2(r2, ((p0 * p0 + p1 * p1) + (p2 * p2 + p3 * p3)) * inv_r2, &range, &range_sigma);
  r->range_m = range + poison;
  r->range_sigma_m = range_sigma + poison;
}

#if defined(__GNUC__) && defined(__x86_64__)
// AVX-512VL adds no vector width here, only 32 registers: the scalar formulas above stay in
// registers (with 16 they spill).
PTZ_NO_SLP __attribute__((target("avx2,fma,avx512f,avx512vl"), flatten)) Triangulation
mid2_single_avx512(const Ray& a, const Ray& b, const TriangulationOptions& options) {
  Triangulation r;
  mid2_fast(a, b, options, &r);
  return r;
}
PTZ_NO_SLP __attribute__((target("avx2,fma"), flatten)) Triangulation mid2_single_avx2(
    const Ray& a, const Ray& b, const TriangulationOptions& options) {
  Triangulation r;
  mid2_fast(a, b, options, &r);
  return r;
}
#endif
PTZ_NO_SLP PTZ_FLATTEN Triangulation mid2_single_generic(const Ray& a, const Ray& b,
                                                         const TriangulationOptions& options) {
  Triangulation r;
  mid2_fast(a, b, options, &r);
  return r;
}
using Mid2SingleFn = Triangulation (*)(const Ray&, const Ray&, const TriangulationOptions&);
Mid2SingleFn pick_mid2_single() {
#if defined(__GNUC__) && defined(__x86_64__)
  if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) {
    if (__builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl")) {
      return mid2_single_avx512;
    }
    return mid2_single_avx2;
  }
#endif
  return mid2_single_generic;
}
// Chosen once, at load time (no guard on the per-call path).
const Mid2SingleFn kMid2Single = pick_mid2_single();
#endif  // __SSE2__

}  // namespace

namespace {
// The general path: `flatten` inlines the Eigen expression templates that -O2 would otherwise
// leave as calls; the DLT's SVD and the non-default covariances stay out of line (noinline).
template <typename T>
PTZ_NOINLINE PTZ_FLATTEN TriangulationT<T> triangulate_general(
    const RayT<T>& a, const RayT<T>& b, const TriangulationOptions& options) {
  return triangulate_impl(a, b, options);
}
}  // namespace

// Dispatch only (a tail call: no stack frame of the general path on the default path).
template <typename T>
TriangulationT<T> triangulate(const RayT<T>& a, const RayT<T>& b,
                              const TriangulationOptions& options) {
#if defined(PTZ_TRIANGULATION_FAST_MID2)
  if constexpr (std::is_same_v<T, double>) {
    if (options.method == TriangulationMethod::kMid2) {
      // Static initialisers of other translation units may call in before kMid2Single is set.
      return kMid2Single ? kMid2Single(a, b, options) : mid2_single_generic(a, b, options);
    }
  }
#endif
  return triangulate_general(a, b, options);
}

#if defined(__GNUC__) && defined(__x86_64__) && defined(PTZ_TRIANGULATION_FAST_MID2)
#define PTZ_TRIANGULATION_LANES 1
namespace {
// Mid2 over kLanes pairs at once (structure of arrays in AVX2 registers, chosen at run time): the
// formulas of mid2_fast(), in the same order, evaluated branch-free for every lane, then each
// lane's status picked by the same checks in the same order. Independent pairs fill the pipeline
// instead of waiting on one pair's divide/square-root chain. Without AVX2 the batch runs
// mid2_fast() pair by pair.
// Four lanes with AVX2, eight with AVX-512 (both chosen at run time); masks are the vector
// comparisons' integer vectors. The divide/square-root unit takes as long for eight lanes as for
// one (measured here: 8.2 cycles per square root, 4.3 per divide at any width), so the wider
// blocks halve that cost per pair as well as the multiply-adds.
typedef double V4 __attribute__((vector_size(32)));
typedef long long M4 __attribute__((vector_size(32)));
typedef double V8 __attribute__((vector_size(64)));
typedef long long M8 __attribute__((vector_size(64)));

// Lane-wise square root: one vsqrtpd (clang checks intrinsics against the function's own target,
// so these carry it).
__attribute__((always_inline, target("avx2,fma"))) inline void sqrtv(const V4& x, V4* out) {
  *out = reinterpret_cast<V4>(_mm256_sqrt_pd(reinterpret_cast<__m256d>(x)));
}
__attribute__((always_inline, target("avx2,fma,avx512f,avx512vl,avx512dq"))) inline void sqrtv(
    const V8& x, V8* out) {
  // The zero-masked form with every lane selected: _mm512_sqrt_pd's undefined pass-through
  // operand trips GCC 12's -Wmaybe-uninitialized.
  constexpr __mmask8 kAllLanes = 0xFF;
  *out = reinterpret_cast<V8>(_mm512_maskz_sqrt_pd(kAllLanes, reinterpret_cast<__m512d>(x)));
}

// -O2 does not unroll the blocks' three- and six-step loops over vector arrays by itself: the
// arrays then live on the stack, and a block ran ~3x slower.
#define PTZ_UNROLL _Pragma("GCC unroll 16")
typedef int I4 __attribute__((vector_size(16)));  // status codes of a four-lane block
typedef int I8 __attribute__((vector_size(32)));  // and of an eight-lane block

// A block's rays, one vector per field (lane l = pair l of the block).
template <typename V>
struct Mid2LaneRays {
  V oa[3], da[3], ob[3], db[3], sa, sb;
};
// A block's results, one vector per field; status as the enum's value; covariance xx, xy, xz, yy,
// yz, zz.
template <typename V>
struct Mid2LaneResults {
  V status, point[3], cov[6], range, range_sigma, sin_parallax, cos_parallax;
};
// The columns of one call of the column batch (RayColumns: origin x y z, direction x y z, sigma).
struct Mid2Columns {
  const double* a[7];
  const double* b[7];
  TriangulationStatus* status;
  double* point[3];
  double* covariance[6];
  double *range_m, *range_sigma_m, *sin_parallax, *cos_parallax;
};

#define PTZ_MID2_BLOCK_TARGET "avx2,fma"
#define PTZ_MID2_COMPUTE mid2_compute_avx2
#define PTZ_MID2_BLOCK mid2_block_avx2
#define PTZ_MID2_BLOCK_COLUMNS mid2_block_columns_avx2
#define PTZ_MID2_GATHER gather_avx2
#define PTZ_MID2_TRANSPOSE8 transpose8_avx2
#include "core/triangulation_block.inc"
#undef PTZ_MID2_BLOCK_TARGET
#undef PTZ_MID2_COMPUTE
#undef PTZ_MID2_BLOCK
#undef PTZ_MID2_BLOCK_COLUMNS
#undef PTZ_MID2_GATHER
#undef PTZ_MID2_TRANSPOSE8
#define PTZ_MID2_BLOCK_TARGET "avx2,fma,avx512f,avx512vl,avx512dq"
#define PTZ_MID2_COMPUTE mid2_compute_avx512
#define PTZ_MID2_BLOCK mid2_block_avx512
#define PTZ_MID2_BLOCK_COLUMNS mid2_block_columns_avx512
#define PTZ_MID2_GATHER gather_avx512
#define PTZ_MID2_TRANSPOSE8 transpose8_avx512
#include "core/triangulation_block.inc"
#undef PTZ_MID2_BLOCK_TARGET
#undef PTZ_MID2_COMPUTE
#undef PTZ_MID2_BLOCK
#undef PTZ_MID2_BLOCK_COLUMNS
#undef PTZ_MID2_GATHER
#undef PTZ_MID2_TRANSPOSE8

// Which vector blocks this CPU runs (detected once).
struct BatchLanes {
  bool avx2 = false;    // four-lane blocks: AVX2 + FMA
  bool avx512 = false;  // eight-lane blocks: AVX-512 F, VL, DQ as well
};
const BatchLanes& batch_lanes() {
  static const BatchLanes lanes = [] {
    BatchLanes l;
    l.avx2 = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
    l.avx512 = l.avx2 && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl") &&
               __builtin_cpu_supports("avx512dq");
    return l;
  }();
  return lanes;
}

// Returns the number of pairs done (whole blocks). noinline: clang's `flatten` on
// triangulate_batch() would otherwise inline these into baseline-ISA code (SSE2 halves).
PTZ_NOINLINE PTZ_FLATTEN __attribute__((target("avx2,fma"))) size_t mid2_batch_avx2(
    const Ray* a, const Ray* b, Triangulation* out, size_t n, const TriangulationOptions& options) {
  constexpr size_t kN = 4;
  for (size_t k = 0; k + kN <= n; k += kN) mid2_block_avx2<V4, M4>(a + k, b + k, out + k, options);
  return n / kN * kN;
}
PTZ_NOINLINE PTZ_FLATTEN __attribute__((target("avx2,fma,avx512f,avx512vl,avx512dq"))) size_t
mid2_batch_avx512(const Ray* a, const Ray* b, Triangulation* out, size_t n,
                  const TriangulationOptions& options) {
  constexpr size_t kN = 8;
  for (size_t k = 0; k + kN <= n; k += kN)
    mid2_block_avx512<V8, M8>(a + k, b + k, out + k, options);
  return n / kN * kN;
}
// The column batch's blocks from pair `first` on; returns the pair after the last block done.
PTZ_NOINLINE PTZ_FLATTEN __attribute__((target("avx2,fma"))) size_t mid2_columns_avx2(
    const Mid2Columns& c, size_t first, size_t n, const TriangulationOptions& options) {
  constexpr size_t kN = 4;
  size_t k = first;
  for (; k + kN <= n; k += kN) mid2_block_columns_avx2<V4, M4, I4>(c, k, options);
  return k;
}
PTZ_NOINLINE PTZ_FLATTEN __attribute__((target("avx2,fma,avx512f,avx512vl,avx512dq"))) size_t
mid2_columns_avx512(const Mid2Columns& c, size_t first, size_t n,
                    const TriangulationOptions& options) {
  constexpr size_t kN = 8;
  size_t k = first;
  for (; k + kN <= n; k += kN) mid2_block_columns_avx512<V8, M8, I8>(c, k, options);
  return k;
}

}  // namespace
#endif

template <typename T>
PTZ_FLATTEN void triangulate_batch(std::span<const RayT<T>> a, std::span<const RayT<T>> b,
                                   std::span<TriangulationT<T>> out,
                                   const TriangulationOptions& options) {
  const size_t n = std::min({a.size(), b.size(), out.size()});
  size_t done = 0;
#if defined(PTZ_TRIANGULATION_LANES)
  if constexpr (std::is_same_v<T, double>) {
    if (options.method == TriangulationMethod::kMid2) {
      const BatchLanes& lanes = batch_lanes();
      const bool avx2 = lanes.avx2, avx512 = lanes.avx512;
      // Eight-lane blocks, then at most one four-lane block, then single calls.
      if (avx512) done = mid2_batch_avx512(a.data(), b.data(), out.data(), n, options);
      if (avx2) {
        done +=
            mid2_batch_avx2(a.data() + done, b.data() + done, out.data() + done, n - done, options);
      }
    }
  }
#endif
  for (size_t i = done; i < n; ++i) out[i] = triangulate(a[i], b[i], options);
}

template <typename T>
void triangulate_batch(const RayColumnsT<T>& a, const RayColumnsT<T>& b,
                       TriangulationColumnsT<T>* out, const TriangulationOptions& options) {
  const size_t n = std::min({a.size(), b.size(), out->size()});
  size_t done = 0;
#if defined(PTZ_TRIANGULATION_LANES)
  if constexpr (std::is_same_v<T, double>) {
    if (options.method == TriangulationMethod::kMid2) {
      const BatchLanes& lanes = batch_lanes();
      const bool avx2 = lanes.avx2, avx512 = lanes.avx512;
      Mid2Columns c;
      for (int k = 0; k < 3; ++k) {
        c.a[k] = a.origin[k].data(), c.a[3 + k] = a.direction[k].data();
        c.b[k] = b.origin[k].data(), c.b[3 + k] = b.direction[k].data();
        c.point[k] = out->point[k].data();
      }
      c.a[6] = a.sigma_rad.data(), c.b[6] = b.sigma_rad.data();
      c.status = out->status.data();
      for (int e = 0; e < 6; ++e) c.covariance[e] = out->covariance[e].data();
      c.range_m = out->range_m.data(), c.range_sigma_m = out->range_sigma_m.data();
      c.sin_parallax = out->sin_parallax.data(), c.cos_parallax = out->cos_parallax.data();
      // Eight-lane blocks, then at most one four-lane block, then single calls.
      if (avx512) done = mid2_columns_avx512(c, done, n, options);
      if (avx2) done = mid2_columns_avx2(c, done, n, options);
    }
  }
#endif
  for (size_t i = done; i < n; ++i) out->set(i, triangulate(a.get(i), b.get(i), options));
}

template <typename T>
PTZ_FLATTEN TriangulationT<T> intersect_plane(const RayT<T>& ray, const PlaneT<T>& plane,
                                              const RayPlaneOptions& options) {
  TriangulationT<T> r;
  if (!ray_ok(ray) || !plane.normal.allFinite() || !(plane.normal.squaredNorm() > T(0)) ||
      !std::isfinite(plane.offset_m) || !std::isfinite(plane.offset_sigma_m) ||
      plane.offset_sigma_m < T(0)) {
    return r;
  }
  const Vec3<T> d = ray.direction.normalized();
  const Vec3<T> n = plane.normal.normalized();
  const T nd = n.dot(d);
  // Offset of the plane in the frame centred at the ray origin.
  const T h = plane.offset_m / plane.normal.norm() - n.dot(ray.origin);
  r.grazing_rad = std::atan2(std::abs(nd), n.cross(d).norm());
  if (nd == T(0)) {
    r.status = TriangulationStatus::kParallel;
    return r;
  }
  const T s = h / nd;  // signed distance along the ray
  r.point = ray.origin + s * d;
  if (!(s > T(0))) {
    r.status = TriangulationStatus::kBehindCamera;
    return r;
  }
  if (!(r.grazing_rad >= T(options.min_grazing_rad))) {
    r.status = TriangulationStatus::kGrazing;
    return r;
  }
  r.status = TriangulationStatus::kValid;
  r.range_m = s;
  if (!options.compute_covariance) return r;
  // x = o + d (h / n.d):  dx/dd = s (I - d n^T / n.d),  dx/dh = d / n.d.
  const Mat3<T> j = s * (Mat3<T>::Identity() - d * n.transpose() / nd);
  r.covariance = tangent_covariance(j, d, ray.sigma_rad) +
                 (plane.offset_sigma_m * plane.offset_sigma_m / (nd * nd)) * d * d.transpose();
  finish_range(Vec3<T>(s * d), &r);
  return r;
}

template TriangulationT<double> triangulate(const RayT<double>&, const RayT<double>&,
                                            const TriangulationOptions&);
template TriangulationT<float> triangulate(const RayT<float>&, const RayT<float>&,
                                           const TriangulationOptions&);
template void triangulate_batch(std::span<const RayT<double>>, std::span<const RayT<double>>,
                                std::span<TriangulationT<double>>, const TriangulationOptions&);
template void triangulate_batch(std::span<const RayT<float>>, std::span<const RayT<float>>,
                                std::span<TriangulationT<float>>, const TriangulationOptions&);
template void triangulate_batch(const RayColumnsT<double>&, const RayColumnsT<double>&,
                                TriangulationColumnsT<double>*, const TriangulationOptions&);
template void triangulate_batch(const RayColumnsT<float>&, const RayColumnsT<float>&,
                                TriangulationColumnsT<float>*, const TriangulationOptions&);
template TriangulationT<double> intersect_plane(const RayT<double>&, const PlaneT<double>&,
                                                const RayPlaneOptions&);
template TriangulationT<float> intersect_plane(const RayT<float>&, const PlaneT<float>&,
                                               const RayPlaneOptions&);

}  // namespace ptz::core
