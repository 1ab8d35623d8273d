// Two-ray triangulation and single-ray range against a plane, with a validity code and a
// first-order covariance of the point. Templated on the scalar (float, double); see
// docs/geometry.md for the derivations.
//
// Frames: every vector is in one common frame, normally the world (ENU) frame. Internally the
// maths runs in a frame centred at the first ray's origin (so a point 1000 km away and a 1 m
// baseline lose no digits to large absolute coordinates).
//
// Noise model: each ray direction carries isotropic angular noise, `sigma_rad` per axis in the two
// directions perpendicular to the ray (what a pan/tilt encoder error or a pixel error gives).
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <limits>
#include <new>
#include <span>
#include <vector>

namespace ptz::core {

template <typename T>
struct RayT {
  Eigen::Matrix<T, 3, 1> origin = Eigen::Matrix<T, 3, 1>::Zero();      // m
  Eigen::Matrix<T, 3, 1> direction = Eigen::Matrix<T, 3, 1>::UnitZ();  // any length > 0
  T sigma_rad = T(0);  // 1-sigma angular noise per perpendicular axis, >= 0
};
using Ray = RayT<double>;
using Rayf = RayT<float>;

enum class TriangulationStatus {
  kValid,
  kBehindCamera,  // cheirality: the point (or the rays' closest approach) lies behind a ray origin
  kLowParallax,   // angle between the rays below the threshold (noise- or precision-limited)
  kParallel,      // rays parallel to working precision: no intersection at all
  kGrazing,       // ray-plane: the ray meets the plane at too shallow an angle
  kInvalidInput,  // NaN / Inf, zero direction, negative sigma, coincident ray origins
};
const char* to_string(TriangulationStatus status);

enum class TriangulationMethod {
  // Lee & Civera, "Triangulation: Why Optimize?" (BMVC 2019), method Mid2: depths from the law
  // of sines on the two rays, point = midpoint of the two depth points. Default.
  kMid2,
  // Classic midpoint of the common perpendicular of the two rays.
  kMidpoint,
  // Linear homogeneous DLT (two rows per ray, smallest right singular vector); a test oracle.
  kDlt,
};
const char* to_string(TriangulationMethod method);

struct TriangulationOptions {
  TriangulationMethod method = TriangulationMethod::kMid2;
  // A valid result needs tan(parallax) >= max(min_parallax_rad, min_parallax_sigmas *
  // sigma_parallax) (the same as parallax >= threshold to within threshold^3 / 3, without a
  // transcendental call), where sigma_parallax = sqrt(sigma_a^2 + sigma_b^2) is the noise of the
  // parallax angle itself (below ~1 sigma the range is not determined at all); and
  // sin(parallax) >= kPrecisionParallaxEps * epsilon(T) (what T can resolve at all).
  double min_parallax_rad = 0.0;
  double min_parallax_sigmas = 1.0;
  // Compute the covariance (else it is left zero and range_sigma_m is NaN).
  bool compute_covariance = true;
  // Throws std::invalid_argument naming the bad field.
  void check() const;
};

// Parallax below this many machine epsilons of T cannot be resolved: the rounding of the unit
// directions alone (a few epsilon) would move the range by > 1 %.
inline constexpr double kPrecisionParallaxEps = 256.0;
// Parallax below this many epsilons (cross product of the unit directions) counts as parallel.
inline constexpr double kParallelEps = 4.0;

template <typename T>
struct TriangulationT {
  TriangulationStatus status = TriangulationStatus::kInvalidInput;
  // The point in the rays' frame; NaN when the status is kParallel or kInvalidInput. For other
  // invalid statuses it holds the method's (meaningless) point for diagnosis only.
  Eigen::Matrix<T, 3, 1> point =
      Eigen::Matrix<T, 3, 1>::Constant(std::numeric_limits<T>::quiet_NaN());
  // First-order covariance of `point` (m^2) from the rays' angular sigmas.
  Eigen::Matrix<T, 3, 3> covariance = Eigen::Matrix<T, 3, 3>::Zero();
  T range_m = std::numeric_limits<T>::quiet_NaN();        // |point - first ray origin|
  T range_sigma_m = std::numeric_limits<T>::quiet_NaN();  // sqrt(u' C u), u along that range
  // Angle between the two rays as sine and cosine (no transcendental call in the hot path);
  // NaN for invalid input.
  T sin_parallax = std::numeric_limits<T>::quiet_NaN();
  T cos_parallax = std::numeric_limits<T>::quiet_NaN();
  T grazing_rad = std::numeric_limits<T>::quiet_NaN();  // ray-plane only: angle ray to plane
  T parallax_rad() const { return std::atan2(sin_parallax, cos_parallax); }
  bool valid() const { return status == TriangulationStatus::kValid; }
};
using Triangulation = TriangulationT<double>;

// Triangulates two rays. Never throws (options are assumed check()ed); never returns a valid
// status with a non-finite point.
template <typename T>
TriangulationT<T> triangulate(const RayT<T>& a, const RayT<T>& b,
                              const TriangulationOptions& options = {});

// Triangulates a[i] with b[i] into out[i] for i < min(a.size(), b.size(), out.size()): the same
// results as triangulate() per pair, without the per-call overhead (one call for a batch of
// tracks or Monte-Carlo trials). Never throws, never allocates.
template <typename T>
void triangulate_batch(std::span<const RayT<T>> a, std::span<const RayT<T>> b,
                       std::span<TriangulationT<T>> out, const TriangulationOptions& options = {});

// Allocator of the column types below: every column starts on a 64-byte boundary (a cache line,
// one eight-lane vector), so the batch's blocks load and store whole aligned vectors.
template <typename T>
struct ColumnAllocator {
  using value_type = T;
  static constexpr std::align_val_t kAlignment{64};
  ColumnAllocator() = default;
  template <typename U>
  ColumnAllocator(const ColumnAllocator<U>&) {}
  T* allocate(size_t n) { return static_cast<T*>(::operator new(n * sizeof(T), kAlignment)); }
  void deallocate(T* p, size_t) { ::operator delete(p, kAlignment); }
  template <typename U>
  bool operator==(const ColumnAllocator<U>&) const {
    return true;
  }
};
template <typename T>
using Column = std::vector<T, ColumnAllocator<T>>;

// Rays as a structure of arrays: entry i of every column is ray i (same frame, units and meaning
// as RayT). The layout of the column overload of triangulate_batch(), which loads and stores whole
// vectors of pairs instead of gathering 56-byte rays and scattering 144-byte results.
template <typename T>
struct RayColumnsT {
  Column<T> origin[3];     // x, y, z (m)
  Column<T> direction[3];  // x, y, z; any length > 0
  Column<T> sigma_rad;     // >= 0
  // The shortest column's length (columns resized apart are never read past their end).
  size_t size() const {
    size_t n = sigma_rad.size();
    for (int k = 0; k < 3; ++k) n = std::min({n, origin[k].size(), direction[k].size()});
    return n;
  }
  void resize(size_t n) {
    for (int k = 0; k < 3; ++k) origin[k].resize(n), direction[k].resize(n);
    sigma_rad.resize(n);
  }
  void set(size_t i, const RayT<T>& r) {
    for (int k = 0; k < 3; ++k) origin[k][i] = r.origin[k], direction[k][i] = r.direction[k];
    sigma_rad[i] = r.sigma_rad;
  }
  RayT<T> get(size_t i) const {
    RayT<T> r;
    for (int k = 0; k < 3; ++k) r.origin[k] = origin[k][i], r.direction[k] = direction[k][i];
    r.sigma_rad = sigma_rad[i];
    return r;
  }
};
using RayColumns = RayColumnsT<double>;

// Two-ray results as a structure of arrays: entry i of every column is result i, the fields of
// TriangulationT (grazing_rad, meaningless for two rays, is not stored). The covariance is stored
// as its six unique entries (it is symmetric).
template <typename T>
struct TriangulationColumnsT {
  enum CovarianceEntry { kXX, kXY, kXZ, kYY, kYZ, kZZ, kCovarianceEntries };
  Column<TriangulationStatus> status;
  Column<T> point[3];
  Column<T> covariance[kCovarianceEntries];  // m^2
  Column<T> range_m, range_sigma_m, sin_parallax, cos_parallax;
  size_t size() const {
    size_t n = std::min({status.size(), range_m.size(), range_sigma_m.size(), sin_parallax.size(),
                         cos_parallax.size()});
    for (const auto& c : point) n = std::min(n, c.size());
    for (const auto& c : covariance) n = std::min(n, c.size());
    return n;
  }
  void resize(size_t n) {
    status.resize(n);
    for (auto& c : point) c.resize(n);
    for (auto& c : covariance) c.resize(n);
    range_m.resize(n), range_sigma_m.resize(n), sin_parallax.resize(n), cos_parallax.resize(n);
  }
  void set(size_t i, const TriangulationT<T>& t) {
    status[i] = t.status;
    for (int k = 0; k < 3; ++k) point[k][i] = t.point[k];
    covariance[kXX][i] = t.covariance(0, 0), covariance[kXY][i] = t.covariance(0, 1);
    covariance[kXZ][i] = t.covariance(0, 2), covariance[kYY][i] = t.covariance(1, 1);
    covariance[kYZ][i] = t.covariance(1, 2), covariance[kZZ][i] = t.covariance(2, 2);
    range_m[i] = t.range_m, range_sigma_m[i] = t.range_sigma_m;
    sin_parallax[i] = t.sin_parallax, cos_parallax[i] = t.cos_parallax;
  }
  TriangulationT<T> get(size_t i) const {
    TriangulationT<T> t;
    t.status = status[i];
    for (int k = 0; k < 3; ++k) t.point[k] = point[k][i];
    const T xx = covariance[kXX][i], xy = covariance[kXY][i], xz = covariance[kXZ][i];
    const T yy = covariance[kYY][i], yz = covariance[kYZ][i], zz = covariance[kZZ][i];
    t.covariance << xx, xy, xz, xy, yy, yz, xz, yz, zz;
    t.range_m = range_m[i], t.range_sigma_m = range_sigma_m[i];
    t.sin_parallax = sin_parallax[i], t.cos_parallax = cos_parallax[i];
    return t;
  }
};
using TriangulationColumns = TriangulationColumnsT<double>;

// The column form of triangulate_batch(): pair i = (a.get(i), b.get(i)) into out->set(i, ...) for
// i < min(a.size(), b.size(), out->size()), the same results as triangulate() per pair (status
// exactly, numbers to rounding). `out` must be sized by the caller. Never throws, never allocates.
template <typename T>
void triangulate_batch(const RayColumnsT<T>& a, const RayColumnsT<T>& b,
                       TriangulationColumnsT<T>* out, const TriangulationOptions& options = {});

// Plane n . x = offset (n unit length after normalisation), with a 1-sigma uncertainty of the
// offset (e.g. the ground height), in the rays' frame.
template <typename T>
struct PlaneT {
  Eigen::Matrix<T, 3, 1> normal = Eigen::Matrix<T, 3, 1>::UnitZ();
  T offset_m = T(0);
  T offset_sigma_m = T(0);
  // Horizontal plane z = height (ENU: ground at that height).
  static PlaneT horizontal(T height_m, T sigma_m = T(0)) {
    PlaneT p;
    p.offset_m = height_m;
    p.offset_sigma_m = sigma_m;
    return p;
  }
};
using Plane = PlaneT<double>;

struct RayPlaneOptions {
  // Rays meeting the plane at less than this angle are rejected (kGrazing): the range error
  // grows as 1/sin(angle) and the flat-plane assumption fails first.
  double min_grazing_rad = 0.0174532925199432957;  // 1 degree
  bool compute_covariance = true;
  void check() const;
};

// Intersects a ray with a plane (single-camera range against the ground). kBehindCamera when the
// plane is behind the ray origin, kGrazing below min_grazing_rad, kParallel for a ray exactly in
// the plane's direction. The covariance includes the plane's offset sigma.
template <typename T>
TriangulationT<T> intersect_plane(const RayT<T>& ray, const PlaneT<T>& plane,
                                  const RayPlaneOptions& options = {});

}  // namespace ptz::core
