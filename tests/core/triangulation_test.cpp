#include "core/triangulation.hpp"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

namespace ptz::core {
namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
const TriangulationMethod kAllMethods[] = {
    TriangulationMethod::kMid2, TriangulationMethod::kMidpoint, TriangulationMethod::kDlt};

Ray ray_to(const Eigen::Vector3d& origin, const Eigen::Vector3d& target, double sigma = 0.0) {
  return Ray{origin, (target - origin).normalized(), sigma};
}

TriangulationOptions with(TriangulationMethod m) {
  TriangulationOptions o;
  o.method = m;
  return o;
}

// Unit vector perpendicular to v.
Eigen::Vector3d perpendicular(const Eigen::Vector3d& v) {
  Eigen::Vector3d p = v.cross(Eigen::Vector3d::UnitZ());
  if (p.norm() < 0.1) p = v.cross(Eigen::Vector3d::UnitX());
  return p.normalized();
}

// Rotates unit v by a Gaussian angle of `sigma` rad per perpendicular axis (exact exponential map).
Eigen::Vector3d perturb(const Eigen::Vector3d& v, double sigma, std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, sigma);
  const Eigen::Vector3d e0 = perpendicular(v), e1 = v.cross(e0);
  const Eigen::Vector3d w = n(rng) * e0 + n(rng) * e1;
  const double angle = w.norm();
  if (angle == 0.0) return v;
  return std::cos(angle) * v + std::sin(angle) * (w / angle);
}

bool in_front(const Ray& r, const Eigen::Vector3d& p) {
  return (p - r.origin).dot(r.direction) > 0;
}

TEST(Triangulation, ExactRaysGiveThePointWithEveryMethod) {
  const Eigen::Vector3d target(12.0, 230.0, 31.0);
  const Ray a = ray_to({-0.7, 0.1, 1.0}, target, 1e-4);
  const Ray b = ray_to({0.8, -0.2, 1.2}, target, 2e-4);
  for (const auto m : kAllMethods) {
    const Triangulation t = triangulate(a, b, with(m));
    ASSERT_TRUE(t.valid()) << to_string(m) << ": " << to_string(t.status);
    EXPECT_LT((t.point - target).norm(), 1e-9 * target.norm()) << to_string(m);
    EXPECT_NEAR(t.range_m, (target - a.origin).norm(), 1e-8);
    EXPECT_GT(t.range_sigma_m, 0.0);
    EXPECT_TRUE(t.covariance.allFinite());
    EXPECT_GT(t.covariance.determinant(), 0.0);
  }
}

TEST(Triangulation, ExactlyParallelRaysAreRejected) {
  for (const auto m : kAllMethods) {
    const Ray a{{0, 0, 0}, {0, 1, 0}, 1e-4};
    const Ray b{{1, 0, 0}, {0, 1, 0}, 1e-4};
    Triangulation t = triangulate(a, b, with(m));
    EXPECT_EQ(t.status, TriangulationStatus::kParallel) << to_string(m);
    EXPECT_FALSE(t.valid());
    EXPECT_TRUE(std::isnan(t.point.x()));
    EXPECT_EQ(t.parallax_rad(), 0.0);
    // Anti-parallel and same direction with different lengths.
    t = triangulate(a, Ray{{1, 0, 0}, {0, -3, 0}, 1e-4}, with(m));
    EXPECT_EQ(t.status, TriangulationStatus::kParallel);
    t = triangulate(a, Ray{{1, 0, 0}, {0, 5, 0}, 1e-4}, with(m));
    EXPECT_EQ(t.status, TriangulationStatus::kParallel);
  }
}

TEST(Triangulation, DivergingRaysWithDltBehindBothCamerasAreRejected) {
  // The rays' lines meet 50 m *behind* both origins (plus a small skew).
  const Ray a{{0, 0, 0}, Eigen::Vector3d(-0.01, 1, 0.0).normalized(), 1e-4};
  const Ray b{{1, 0, 0}, Eigen::Vector3d(0.01, 1, 0.001).normalized(), 1e-4};
  const Triangulation dlt = triangulate(a, b, with(TriangulationMethod::kDlt));
  // The hard case really is one: the oracle's point lies behind both cameras.
  ASSERT_TRUE(dlt.point.allFinite());
  EXPECT_FALSE(in_front(a, dlt.point));
  EXPECT_FALSE(in_front(b, dlt.point));
  EXPECT_NEAR(dlt.point.y(), -50.0, 1.0);
  for (const auto m : kAllMethods) {
    const Triangulation t = triangulate(a, b, with(m));
    EXPECT_EQ(t.status, TriangulationStatus::kBehindCamera) << to_string(m);
    EXPECT_FALSE(t.valid());
  }
  // One ray converging, the other pointing away: also behind one camera.
  const Ray away{{1, 0, 0}, Eigen::Vector3d(-0.3, -1, 0).normalized(), 1e-4};
  const Ray fwd{{0, 0, 0}, Eigen::Vector3d(0.5, 1, 0).normalized(), 1e-4};
  for (const auto m : kAllMethods) {
    EXPECT_EQ(triangulate(fwd, away, with(m)).status, TriangulationStatus::kBehindCamera);
  }
}

TEST(Triangulation, MicroradianParallaxAt1000kmDouble) {
  // 1 m baseline, target 1000 km away on the perpendicular bisector: parallax 1 urad.
  const Eigen::Vector3d target(0.5, 1.0e6, 0.0);
  for (const auto m : kAllMethods) {
    const Triangulation t =
        triangulate(ray_to({0, 0, 0}, target), ray_to({1, 0, 0}, target), with(m));
    ASSERT_TRUE(t.valid()) << to_string(m) << ": " << to_string(t.status);
    EXPECT_NEAR(t.parallax_rad(), 1e-6, 1e-12);
    EXPECT_LT((t.point - target).norm(), 1e-6 * 1e6) << to_string(m);  // 1 ppm of range
  }
  // Same geometry far from the world origin and rotated: the origin-centred frame keeps digits.
  const Eigen::Matrix3d rot =
      Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  const Eigen::Vector3d shift(3.0e5, -2.0e5, 1.0e3);
  const Eigen::Vector3d o0 = shift, o1 = shift + rot * Eigen::Vector3d(1, 0, 0);
  const Eigen::Vector3d far = shift + rot * target;
  const Triangulation t = triangulate(ray_to(o0, far), ray_to(o1, far));
  ASSERT_TRUE(t.valid());
  EXPECT_LT((t.point - far).norm(), 1e-3 * 1e6);  // direction rounding at |shift| ~ 3e5 m
}

TEST(Triangulation, MicroradianParallaxAt1000kmFloatFailsCleanly) {
  const Eigen::Vector3f target(0.5f, 1.0e6f, 0.0f);
  const Rayf a{{0, 0, 0}, target.normalized(), 0.0f};
  const Rayf b{{1, 0, 0}, (target - Eigen::Vector3f(1, 0, 0)).normalized(), 0.0f};
  for (const auto m : kAllMethods) {
    const TriangulationT<float> t = triangulate(a, b, with(m));
    // Float cannot resolve 1 urad (epsilon 1.2e-7): a clean low-parallax status, no number.
    EXPECT_EQ(t.status, TriangulationStatus::kLowParallax) << to_string(m);
    EXPECT_FALSE(t.valid());
    EXPECT_TRUE(std::isfinite(t.parallax_rad()));
    EXPECT_LT(t.parallax_rad(), 2e-6f);
  }
  // Float does work where the parallax is resolvable: 1 km with a 1 m baseline (1 mrad).
  const Eigen::Vector3f near(0.5f, 1000.0f, 0.0f);
  const TriangulationT<float> ok =
      triangulate(Rayf{{0, 0, 0}, near.normalized(), 1e-4f},
                  Rayf{{1, 0, 0}, (near - Eigen::Vector3f(1, 0, 0)).normalized(), 1e-4f});
  ASSERT_TRUE(ok.valid()) << to_string(ok.status);
  EXPECT_LT((ok.point - near).norm(), 1e-3f * 1000.0f);
  EXPECT_TRUE(ok.covariance.allFinite());
}

TEST(Triangulation, TargetNearTheEpipole) {
  // Target almost on the baseline line beyond camera b: both rays nearly along the baseline.
  const Eigen::Vector3d target(10.0, 1e-3, 1e-3);
  const Ray a = ray_to({0, 0, 0}, target, 1e-5);
  const Ray b = ray_to({1, 0, 0}, target, 1e-5);
  for (const auto m : kAllMethods) {
    const Triangulation t = triangulate(a, b, with(m));
    ASSERT_TRUE(t.valid()) << to_string(m) << ": " << to_string(t.status);
    EXPECT_LT((t.point - target).norm(), 1e-7) << to_string(m);
    // The uncertainty is elongated along the baseline (the rays' common direction).
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(t.covariance);
    EXPECT_GT(std::abs(eig.eigenvectors().col(2).x()), 0.999) << to_string(m);
    EXPECT_GT(eig.eigenvalues()(2), 1e4 * eig.eigenvalues()(1));
  }
  // Exactly on the baseline line: the rays coincide as lines -> parallel.
  const Triangulation on =
      triangulate(ray_to({0, 0, 0}, {10, 0, 0}), ray_to({1, 0, 0}, {10, 0, 0}));
  EXPECT_EQ(on.status, TriangulationStatus::kParallel);
}

TEST(Triangulation, NanAndInfInputsAreRejectedWithAReason) {
  const Eigen::Vector3d target(0, 100, 0);
  const Ray good_a = ray_to({0, 0, 0}, target, 1e-4);
  const Ray good_b = ray_to({1, 0, 0}, target, 1e-4);
  std::vector<Ray> bad;
  for (const double v : {kNan, kInf, -kInf}) {
    for (int i = 0; i < 3; ++i) {
      Ray r = good_a;
      r.origin(i) = v;
      bad.push_back(r);
      r = good_a;
      r.direction(i) = v;
      bad.push_back(r);
    }
    Ray r = good_a;
    r.sigma_rad = v;
    bad.push_back(r);
  }
  Ray neg = good_a;
  neg.sigma_rad = -1e-4;
  bad.push_back(neg);
  Ray zero = good_a;
  zero.direction.setZero();
  bad.push_back(zero);
  for (const auto m : kAllMethods) {
    for (const Ray& r : bad) {
      for (const bool first : {true, false}) {
        const Triangulation t =
            first ? triangulate(r, good_b, with(m)) : triangulate(good_b, r, with(m));
        EXPECT_EQ(t.status, TriangulationStatus::kInvalidInput);
        EXPECT_FALSE(t.valid());
        EXPECT_TRUE(std::isnan(t.point.x()));
        EXPECT_TRUE(std::isnan(t.range_m));
      }
    }
    // Coincident origins: no baseline.
    EXPECT_EQ(triangulate(good_a, ray_to({0, 0, 0}, {1, 100, 0}), with(m)).status,
              TriangulationStatus::kInvalidInput);
  }
  EXPECT_STRNE(to_string(TriangulationStatus::kInvalidInput), "unknown");
}

TEST(Triangulation, LowParallaxAgainstNoiseAndThreshold) {
  const Eigen::Vector3d target(0.5, 5000.0, 0.0);  // parallax 0.2 mrad
  Triangulation t =
      triangulate(ray_to({0, 0, 0}, target, 4.5e-4), ray_to({1, 0, 0}, target, 4.5e-4));
  EXPECT_EQ(t.status, TriangulationStatus::kLowParallax);
  t = triangulate(ray_to({0, 0, 0}, target, 1e-5), ray_to({1, 0, 0}, target, 1e-5));
  EXPECT_TRUE(t.valid());
  TriangulationOptions o;
  o.min_parallax_rad = 1e-3;
  t = triangulate(ray_to({0, 0, 0}, target, 1e-5), ray_to({1, 0, 0}, target, 1e-5), o);
  EXPECT_EQ(t.status, TriangulationStatus::kLowParallax);
  o.min_parallax_rad = -1.0;
  EXPECT_THROW(o.check(), std::invalid_argument);
  o = {};
  o.min_parallax_sigmas = kNan;
  EXPECT_THROW(o.check(), std::invalid_argument);
  EXPECT_NO_THROW(TriangulationOptions{}.check());
}

// Numeric Jacobian of the method's point through the public API vs the analytic covariance.
TEST(Triangulation, AnalyticCovarianceMatchesNumericJacobian) {
  const Eigen::Vector3d target(40.0, 300.0, 25.0);
  const Ray a = ray_to({-0.5, 0, 0}, target, 3e-4);
  const Ray b = ray_to({1.0, 0.3, 0.2}, target, 1e-4);
  for (const auto m : kAllMethods) {
    TriangulationOptions o = with(m);
    const Triangulation t = triangulate(a, b, o);
    ASSERT_TRUE(t.valid());
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    const double h = 1e-7;
    for (int ray = 0; ray < 2; ++ray) {
      const Ray& r = ray == 0 ? a : b;
      const Eigen::Vector3d e0 = perpendicular(r.direction), e1 = r.direction.cross(e0);
      for (const Eigen::Vector3d& e : {e0, e1}) {
        Ray p = r, q = r;
        p.direction = (r.direction + h * e).normalized();
        q.direction = (r.direction - h * e).normalized();
        const Eigen::Vector3d xp =
            ray == 0 ? triangulate(p, b, o).point : triangulate(a, p, o).point;
        const Eigen::Vector3d xq =
            ray == 0 ? triangulate(q, b, o).point : triangulate(a, q, o).point;
        const Eigen::Vector3d col = (xp - xq) / (2 * std::atan(h));
        cov += r.sigma_rad * r.sigma_rad * col * col.transpose();
      }
    }
    EXPECT_LT((cov - t.covariance).norm(), 1e-5 * cov.norm()) << to_string(m);
  }
}

struct CoverageCase {
  const char* name;
  Eigen::Vector3d origin_a, origin_b, target;
  double sigma_a, sigma_b;
};

// Every reported sigma against the scatter of 20 000 simulated trials.
TEST(Triangulation, ReportedSigmaMatchesMonteCarloScatter) {
  const CoverageCase cases[] = {
      {"broadside 150 m, B 1.5 m, 0.45 mrad",
       {-0.75, 0, 0},
       {0.75, 0, 0},
       {0, 150, 5},
       4.5e-4,
       4.5e-4},
      {"oblique 400 m, B 2 m, unequal sigma",
       {0, 0, 0},
       {2, 0.3, 0.1},
       {-180, 350, 40},
       1e-4,
       3e-4},
  };
  constexpr int kTrials = 20000;
  for (const auto& c : cases) {
    for (const auto m : kAllMethods) {
      std::mt19937_64 rng(42);
      const Ray a0 = ray_to(c.origin_a, c.target, c.sigma_a);
      const Ray b0 = ray_to(c.origin_b, c.target, c.sigma_b);
      const double true_range = (c.target - c.origin_a).norm();
      int valid = 0, range_in = 0;
      int axis_in[3] = {0, 0, 0};
      double sum_err2 = 0.0, sum_sigma2 = 0.0, sum_maha = 0.0;
      for (int i = 0; i < kTrials; ++i) {
        Ray a = a0, b = b0;
        a.direction = perturb(a0.direction, c.sigma_a, rng);
        b.direction = perturb(b0.direction, c.sigma_b, rng);
        const Triangulation t = triangulate(a, b, with(m));
        if (!t.valid()) continue;
        ++valid;
        const double err = t.range_m - true_range;
        sum_err2 += err * err;
        sum_sigma2 += t.range_sigma_m * t.range_sigma_m;
        if (std::abs(err) <= t.range_sigma_m) ++range_in;
        const Eigen::Vector3d e = t.point - c.target;
        sum_maha += e.dot(t.covariance.ldlt().solve(e));
        const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(t.covariance);
        for (int k = 0; k < 3; ++k) {
          if (std::abs(eig.eigenvectors().col(k).dot(e)) <= std::sqrt(eig.eigenvalues()(k))) {
            ++axis_in[k];
          }
        }
      }
      SCOPED_TRACE(std::string(c.name) + " / " + to_string(m));
      ASSERT_EQ(valid, kTrials);
      // Binomial sd of a coverage at 20 000 trials is 0.0033: bounds are ~5 sd.
      EXPECT_NEAR(range_in / double(kTrials), 0.6827, 0.017);
      for (int k = 0; k < 3; ++k) EXPECT_NEAR(axis_in[k] / double(kTrials), 0.6827, 0.017);
      EXPECT_NEAR(std::sqrt(sum_err2 / sum_sigma2), 1.0, 0.05);
      EXPECT_NEAR(sum_maha / kTrials, 3.0, 0.15);  // chi-square with 3 dof
    }
  }
}

TEST(RayPlane, IntersectsGroundAndRejectsBadGeometry) {
  const Plane ground = Plane::horizontal(0.0);
  const Eigen::Vector3d origin(0, 0, 10);
  Triangulation t = intersect_plane(ray_to(origin, {0, 100, 0}, 1e-4), ground);
  ASSERT_TRUE(t.valid()) << to_string(t.status);
  EXPECT_LT((t.point - Eigen::Vector3d(0, 100, 0)).norm(), 1e-9);
  EXPECT_NEAR(t.range_m, std::hypot(100.0, 10.0), 1e-9);
  EXPECT_NEAR(t.grazing_rad, std::atan2(10.0, 100.0), 1e-12);
  // Looking up: the ground is behind the camera.
  t = intersect_plane(Ray{origin, Eigen::Vector3d(0, 1, 0.2).normalized(), 1e-4}, ground);
  EXPECT_EQ(t.status, TriangulationStatus::kBehindCamera);
  // Nearly horizontal: grazing (0.5 deg < 1 deg default).
  t = intersect_plane(Ray{origin, Eigen::Vector3d(0, 1, -std::tan(0.0087)).normalized(), 1e-4},
                      ground);
  EXPECT_EQ(t.status, TriangulationStatus::kGrazing);
  // Exactly horizontal: parallel.
  t = intersect_plane(Ray{origin, Eigen::Vector3d(0, 1, 0), 1e-4}, ground);
  EXPECT_EQ(t.status, TriangulationStatus::kParallel);
  // NaN / Inf anywhere.
  t = intersect_plane(Ray{origin, Eigen::Vector3d(0, kNan, -1), 1e-4}, ground);
  EXPECT_EQ(t.status, TriangulationStatus::kInvalidInput);
  t = intersect_plane(Ray{origin, Eigen::Vector3d(0, 1, -1), 1e-4}, Plane::horizontal(kInf));
  EXPECT_EQ(t.status, TriangulationStatus::kInvalidInput);
  Plane tilted;
  tilted.normal = Eigen::Vector3d(0, 0, 0);
  t = intersect_plane(Ray{origin, Eigen::Vector3d(0, 1, -1), 1e-4}, tilted);
  EXPECT_EQ(t.status, TriangulationStatus::kInvalidInput);
  RayPlaneOptions bad;
  bad.min_grazing_rad = 2.0;
  EXPECT_THROW(bad.check(), std::invalid_argument);
}

TEST(RayPlane, ReportedSigmaMatchesMonteCarloScatter) {
  const Plane ground = Plane::horizontal(-2.0, 0.3);  // ground height known to 0.3 m
  const Eigen::Vector3d origin(5, -3, 12), target(60, 180, -2);
  const Ray r0 = ray_to(origin, target, 1e-3);
  std::mt19937_64 rng(3);
  std::normal_distribution<double> height(0.0, ground.offset_sigma_m);
  constexpr int kTrials = 20000;
  const double true_range = (target - origin).norm();
  int in = 0;
  double sum_err2 = 0, sum_sigma2 = 0;
  for (int i = 0; i < kTrials; ++i) {
    Ray r = r0;
    r.direction = perturb(r0.direction, r0.sigma_rad, rng);
    Plane p = ground;
    p.offset_m += height(rng);
    const Triangulation t = intersect_plane(r, p);
    ASSERT_TRUE(t.valid());
    const double err = t.range_m - true_range;
    sum_err2 += err * err;
    sum_sigma2 += t.range_sigma_m * t.range_sigma_m;
    if (std::abs(err) <= t.range_sigma_m) ++in;
  }
  EXPECT_NEAR(in / double(kTrials), 0.6827, 0.017);
  EXPECT_NEAR(std::sqrt(sum_err2 / sum_sigma2), 1.0, 0.05);
}

TEST(Triangulation, FloatAgreesWithDouble) {
  const Eigen::Vector3d target(30.0, 400.0, 12.0);
  const Ray a = ray_to({-1, 0, 0}, target, 2e-4);
  const Ray b = ray_to({1, 0, 0}, target, 2e-4);
  const Triangulation d = triangulate(a, b);
  const TriangulationT<float> f =
      triangulate(Rayf{a.origin.cast<float>(), a.direction.cast<float>(), float(a.sigma_rad)},
                  Rayf{b.origin.cast<float>(), b.direction.cast<float>(), float(b.sigma_rad)});
  ASSERT_TRUE(f.valid());
  EXPECT_LT((f.point.cast<double>() - d.point).norm(), 1e-3);
  EXPECT_NEAR(f.range_sigma_m, d.range_sigma_m, 1e-3 * d.range_sigma_m);
}

// triangulate_batch() (vectorised Mid2 blocks of 8 and 4 lanes plus single calls) gives what
// triangulate() gives pair by pair: the same status, and the same numbers to rounding, including
// every invalid case.
// Pairs for the batch tests: random geometry with every invalid case mixed in. 407 = 50 x 8 + 4 +
// 3: eight-lane blocks, one four-lane block and single calls with AVX-512 (101 four-lane blocks
// and single calls with AVX2 only).
void hard_pairs(std::vector<Ray>* pa, std::vector<Ray>* pb) {
  std::vector<Ray>& a = *pa;
  std::vector<Ray>& b = *pb;
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Eigen::Vector3d o0(1000.0, -2000.0, 50.0);
  for (int i = 0; i < 407; ++i) {
    const Eigen::Vector3d target = o0 + Eigen::Vector3d(u(rng), u(rng) + 2.0, u(rng)) * 500.0;
    const Eigen::Vector3d o1 = o0 + Eigen::Vector3d(u(rng), u(rng), u(rng)) * 3.0;
    Ray ra = ray_to(o0, target, 1e-4 * (1.0 + u(rng)));
    Ray rb = ray_to(o1, target, 2e-4);
    rb.direction = perturb(rb.direction, 1e-3, rng) * (i % 3 == 0 ? 2.5 : 1.0);  // not unit
    switch (i % 11) {
      case 1: ra.origin.x() = kNan; break;
      case 2: rb.direction.y() = kInf; break;
      case 3: rb.direction = ra.direction; break;   // parallel
      case 4: rb.direction = -ra.direction; break;  // antiparallel
      case 5: rb.origin = ra.origin; break;          // coincident origins
      case 6: rb.direction = (rb.origin - target).normalized(); break;  // behind
      case 7: rb.sigma_rad = -1.0; break;
      case 8: rb.direction = (ra.direction + 1e-7 * perpendicular(ra.direction)).normalized(); break;
      case 9: rb.direction *= 1e200; break;  // finite, but its squared norm overflows
      default: break;
    }
    a.push_back(ra);
    b.push_back(rb);
  }
}

// Batch result against the single call: status exactly, numbers to rounding (the vector code may
// fuse multiply-adds); a diagnostic point of an invalid result can be arbitrarily
// ill-conditioned, so only valid points are compared.
template <typename T>
void expect_same_result(const TriangulationT<T>& batch, const TriangulationT<T>& one, double tol) {
  ASSERT_EQ(batch.status, one.status);
  const auto same = [tol](double x, double y) {
    return (std::isnan(x) && std::isnan(y)) ||
           std::abs(x - y) <= tol * std::max({1.0, std::abs(x), std::abs(y)});
  };
  EXPECT_TRUE(same(batch.sin_parallax, one.sin_parallax));
  EXPECT_TRUE(same(batch.cos_parallax, one.cos_parallax));
  EXPECT_TRUE(std::isnan(batch.grazing_rad));  // ray-plane only
  if (!one.valid()) {
    EXPECT_EQ(batch.point.allFinite(), one.point.allFinite());
    EXPECT_TRUE(batch.covariance.isZero(0));
    EXPECT_TRUE(std::isnan(batch.range_m));
    return;
  }
  for (int k = 0; k < 3; ++k) EXPECT_TRUE(same(batch.point[k], one.point[k]));
  EXPECT_TRUE(same(batch.range_m, one.range_m));
  EXPECT_TRUE(same(batch.range_sigma_m, one.range_sigma_m));
  const double scale = std::max(1e-30, double(one.covariance.cwiseAbs().maxCoeff()));
  EXPECT_LE(double((batch.covariance - one.covariance).cwiseAbs().maxCoeff()), tol * scale);
}

TEST(Triangulation, BatchMatchesSingleCalls) {
  std::vector<Ray> a, b;
  hard_pairs(&a, &b);
  for (const bool covariance : {true, false}) {
    for (const TriangulationMethod m : kAllMethods) {
      TriangulationOptions o = with(m);
      o.compute_covariance = covariance;
      std::vector<Triangulation> out(a.size());
      triangulate_batch<double>(a, b, out, o);
      for (size_t i = 0; i < a.size(); ++i) {
        const Triangulation one = triangulate(a[i], b[i], o);
        SCOPED_TRACE(testing::Message() << "pair " << i << " method " << to_string(m));
        expect_same_result(out[i], one, 1e-9);
      }
    }
  }
}

// One call's depths and cheirality numerators come from Lagrange's identity unless the baseline
// lies within ~14.5 deg of a ray, where they come from cross products; the batch always uses
// cross products. Both sides of that switch, down to 1e-5 rad from the baseline (where the
// identity alone would cancel to ~1e-6 relative), against the batch to 1e-12.
TEST(Triangulation, Mid2DepthsAgreeWithCrossProductsOnBothSidesOfTheEpipoleSwitch) {
  const Eigen::Vector3d oa(3.0, -2.0, 1.0), baseline(2.0, 0.0, 0.0);
  for (const double angle : {1e-5, 1e-3, 0.05, 0.2, 0.25, 0.26, 0.3, 1.0, 1.5}) {
    const Eigen::Vector3d target =
        oa + 200.0 * Eigen::Vector3d(std::cos(angle), std::sin(angle), 0.0);
    std::vector<Ray> a(8, ray_to(oa, target, 1e-9)), b(8, ray_to(oa + baseline, target, 1e-9));
    b[0].direction = (b[0].direction + Eigen::Vector3d(0, 0, 1e-7)).normalized();  // a miss
    for (Ray& r : b) r.direction = b[0].direction;
    std::vector<Triangulation> out(8);
    triangulate_batch<double>(a, b, out);
    const Triangulation one = triangulate(a[0], b[0]);
    SCOPED_TRACE(testing::Message() << "angle to the baseline " << angle << " rad");
    ASSERT_TRUE(one.valid()) << to_string(one.status);
    expect_same_result(out[0], one, 1e-12);
  }
}

}  // namespace
}  // namespace ptz::core

namespace ptz::core {
namespace {

// The default (Mid2, double) fast path's closed-form covariance and range sigma against a
// numeric Jacobian over many random geometries: long and short baselines, non-unit directions,
// unequal sigmas (the cancellations w01 = alpha v1, w11 = beta v0 and sigma_r^2 = sum (x.w)^2 /
// |x|^2 of docs/geometry.md, "Fast path").
TEST(Triangulation, Mid2FastPathCovarianceMatchesNumericJacobianEverywhere) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int checked = 0;
  for (int i = 0; i < 200; ++i) {
    const Eigen::Vector3d oa(u(rng) * 100, u(rng) * 100, u(rng) * 10);
    const double baseline = std::pow(10.0, 2.0 * u(rng));  // 1 cm .. 100 m
    const Eigen::Vector3d ob = oa + baseline * Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
    const double range = std::pow(10.0, 1.0 + 1.5 * (u(rng) + 1.0));  // 10 m .. 10 km
    const Eigen::Vector3d target = oa + range * Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
    Ray a = ray_to(oa, target, 1e-4 * (1.5 + u(rng)));
    Ray b = ray_to(ob, target, 3e-4 * (1.5 + u(rng)));
    b.direction = perturb(b.direction, 1e-5, rng) * (i % 2 ? 3.0 : 1.0);  // a miss; not unit
    const Triangulation t = triangulate(a, b);
    if (!t.valid()) continue;
    ++checked;
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    const double h = 1e-7;
    for (int ray = 0; ray < 2; ++ray) {
      const Ray& r = ray == 0 ? a : b;
      const Eigen::Vector3d d = r.direction.normalized();
      const Eigen::Vector3d e0 = perpendicular(d), e1 = d.cross(e0);
      for (const Eigen::Vector3d& e : {e0, e1}) {
        Ray p = r, q = r;
        p.direction = (d + h * e).normalized();
        q.direction = (d - h * e).normalized();
        const Eigen::Vector3d xp = ray == 0 ? triangulate(p, b).point : triangulate(a, p).point;
        const Eigen::Vector3d xq = ray == 0 ? triangulate(q, b).point : triangulate(a, q).point;
        const Eigen::Vector3d col = (xp - xq) / (2 * std::atan(h));
        cov += r.sigma_rad * r.sigma_rad * col * col.transpose();
      }
    }
    SCOPED_TRACE(testing::Message() << "geometry " << i << " B " << baseline << " R " << range);
    EXPECT_LT((cov - t.covariance).norm(), 1e-4 * cov.norm());
    EXPECT_LT((t.covariance - t.covariance.transpose()).norm(), 1e-12 * cov.norm());
    const Eigen::Vector3d along = (t.point - a.origin).normalized();
    EXPECT_NEAR(t.range_sigma_m, std::sqrt(along.dot(t.covariance * along)),
                1e-9 * t.range_sigma_m);
    EXPECT_NEAR(t.range_m, (t.point - a.origin).norm(), 1e-9 * t.range_m);
  }
  EXPECT_GT(checked, 100);
}

TEST(Triangulation, ColumnBatchMatchesSingleCalls) {
  std::vector<Ray> a, b;
  hard_pairs(&a, &b);
  RayColumns ca, cb;
  ca.resize(a.size());
  cb.resize(b.size());
  for (size_t i = 0; i < a.size(); ++i) ca.set(i, a[i]), cb.set(i, b[i]);
  ASSERT_EQ(ca.get(5).origin, a[5].origin);
  for (const bool covariance : {true, false}) {
    for (const TriangulationMethod m : kAllMethods) {
      TriangulationOptions o = with(m);
      o.compute_covariance = covariance;
      TriangulationColumns out;
      out.resize(a.size());
      triangulate_batch(ca, cb, &out, o);
      for (size_t i = 0; i < a.size(); ++i) {
        SCOPED_TRACE(testing::Message() << "pair " << i << " method " << to_string(m));
        expect_same_result(out.get(i), triangulate(a[i], b[i], o), 1e-9);
      }
    }
  }
  // Float runs the scalar code pair by pair.
  RayColumnsT<float> fa, fb;
  fa.resize(a.size());
  fb.resize(b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    fa.set(i, RayT<float>{a[i].origin.cast<float>(), a[i].direction.cast<float>(),
                          float(a[i].sigma_rad)});
    fb.set(i, RayT<float>{b[i].origin.cast<float>(), b[i].direction.cast<float>(),
                          float(b[i].sigma_rad)});
  }
  TriangulationColumnsT<float> fout;
  fout.resize(a.size());
  triangulate_batch(fa, fb, &fout);
  for (size_t i = 0; i < a.size(); ++i) {
    SCOPED_TRACE(testing::Message() << "float pair " << i);
    expect_same_result(fout.get(i), triangulate(fa.get(i), fb.get(i)), 0.0);
  }
}

TEST(Triangulation, ColumnBatchStopsAtTheShortestColumn) {
  std::vector<Ray> a, b;
  hard_pairs(&a, &b);
  RayColumns ca, cb;
  ca.resize(a.size());
  cb.resize(b.size());
  for (size_t i = 0; i < a.size(); ++i) ca.set(i, a[i]), cb.set(i, b[i]);
  ca.direction[1].resize(21);  // one short input column: 21 pairs (two blocks of 8, 4, 1)
  EXPECT_EQ(ca.size(), 21u);
  TriangulationColumns out;
  out.resize(a.size());
  out.point[2].resize(300);
  EXPECT_EQ(out.size(), 300u);
  // Sentinels past the 21st pair must stay untouched.
  for (size_t i = 21; i < 300; ++i) {
    out.range_m[i] = -1.0;
    out.status[i] = TriangulationStatus::kGrazing;
  }
  triangulate_batch(ca, cb, &out);
  for (size_t i = 0; i < 21; ++i) {
    SCOPED_TRACE(testing::Message() << "pair " << i);
    expect_same_result(out.get(i), triangulate(a[i], b[i]), 1e-9);
  }
  for (size_t i = 21; i < 300; ++i) {
    ASSERT_EQ(out.range_m[i], -1.0);
    ASSERT_EQ(out.status[i], TriangulationStatus::kGrazing);
  }
}

}  // namespace
}  // namespace ptz::core
