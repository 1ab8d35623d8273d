// Suite `triangulation`: Monte-Carlo accuracy, honesty of the reported sigma, validity and speed
// of ptztrack's two-ray triangulation against OpenCV's cv::triangulatePoints, in the same run.
//
// Each case: two ideal gimbals a baseline B apart (east-west), a target at range R on the
// perpendicular bisector, 2 deg above the horizon; both gimbals point at it (GimbalKinematics::
// point_at) and each measured ray gets Gaussian angular noise sigma per camera axis. OpenCV gets
// the same rays as normalised image coordinates with P = [R_cw | -R_cw c] per camera.
#include <time.h>

#include <chrono>
#include <cmath>
#include <limits>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <random>
#include <span>
#include <string>
#include <vector>

#include "bench/bench.hpp"
#include "core/angles.hpp"
#include "core/gimbal.hpp"
#include "core/triangulation.hpp"

namespace ptz::bench {
namespace {

using core::Ray;
using core::Triangulation;
using core::TriangulationMethod;
using core::TriangulationOptions;

constexpr double kRangesM[] = {150.0, 1000.0, 5000.0};
constexpr double kBaselinesM[] = {0.3, 1.5, 2.0};
constexpr double kSigmasRad[] = {0.1e-3, 0.45e-3};
constexpr size_t kTrials = 200000;
constexpr size_t kQuickTrials = 20000;
constexpr size_t kOpenCvSingleCalls = 20000;  // per-call OpenCV timing (allocates per call)
constexpr int kTimingRepeats = 3;
constexpr double kTargetElevationRad = 0.0349065850398865915;  // 2 deg
constexpr double kGoalParallaxRad = 0.00872664625997164788;    // 0.5 deg: goals apply above
constexpr double kOneSigmaCoverage = 0.682689492137;
constexpr double kSameToRounding = 1e-9;  // relative: batch and single call agree to rounding

struct Camera {
  Eigen::Matrix3d world_from_camera_rotation;
  Eigen::Vector3d centre;
};

struct Case {
  double range_m, baseline_m, sigma_rad;
  Camera cam[2];
  Eigen::Vector3d target;
  double true_range_m;  // from camera 0's centre
  double b_perp_m;      // baseline component perpendicular to the line of sight
  double parallax_rad;  // true angle between the rays at the target
};

Case make_case(double range, double baseline, double sigma) {
  Case c{range, baseline, sigma, {}, {}, 0, 0, 0};
  core::Rig rig;
  Eigen::Isometry3d base = Eigen::Isometry3d::Identity();
  base.translation() = Eigen::Vector3d(-baseline / 2, 0, 0);
  rig.master = core::GimbalKinematics(base, {});
  base.translation() = Eigen::Vector3d(baseline / 2, 0, 0);
  rig.slave = core::GimbalKinematics(base, {});
  c.target = range * core::direction_from_az_el(0.0, kTargetElevationRad);
  for (int i = 0; i < 2; ++i) {
    const core::GimbalKinematics& g = i == 0 ? rig.master : rig.slave;
    const core::InverseResult aim = g.point_at(c.target, {});
    const Eigen::Isometry3d pose = g.world_from_camera(aim.joints);
    c.cam[i] = {pose.linear(), pose.translation()};
  }
  c.true_range_m = (c.target - c.cam[0].centre).norm();
  const Eigen::Vector3d los = (c.target - 0.5 * (c.cam[0].centre + c.cam[1].centre)).normalized();
  const Eigen::Vector3d b = c.cam[1].centre - c.cam[0].centre;
  c.b_perp_m = (b - b.dot(los) * los).norm();
  c.parallax_rad = core::angle_between(c.target - c.cam[0].centre, c.target - c.cam[1].centre);
  return c;
}

struct Samples {
  std::vector<Ray> a, b;
  core::RayColumns columns_a, columns_b;  // the same rays as columns
  cv::Mat pts[2];  // 2 x N normalised image coordinates per camera
};

Samples make_samples(const Case& c, size_t n, uint64_t seed) {
  Samples s;
  s.a.resize(n);
  s.b.resize(n);
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, c.sigma_rad);
  for (int i = 0; i < 2; ++i) s.pts[i].create(2, static_cast<int>(n), CV_64F);
  for (size_t k = 0; k < n; ++k) {
    for (int i = 0; i < 2; ++i) {
      // Camera i points at the target: the noise-free ray is the optical axis.
      const double x = std::tan(noise(rng)), y = std::tan(noise(rng));
      s.pts[i].at<double>(0, static_cast<int>(k)) = x;
      s.pts[i].at<double>(1, static_cast<int>(k)) = y;
      const Eigen::Vector3d dir = c.cam[i].world_from_camera_rotation * Eigen::Vector3d(x, y, 1);
      Ray& r = i == 0 ? s.a[k] : s.b[k];
      r = Ray{c.cam[i].centre, dir.normalized(), c.sigma_rad};
    }
  }
  s.columns_a.resize(n);
  s.columns_b.resize(n);
  for (size_t k = 0; k < n; ++k) s.columns_a.set(k, s.a[k]), s.columns_b.set(k, s.b[k]);
  return s;
}

struct Stats {
  double sum_err = 0, sum_err2 = 0, sum_sigma = 0;
  size_t valid = 0, in_1sigma = 0, false_valid = 0, n = 0;
  bool has_sigma = true;
};

// Median CPU time of this thread per call of fn(i), i in [0, n), over kTimingRepeats passes. CPU
// time, not wall time: the benchmark machine is shared, and both sides are timed the same way.
double thread_cpu_ns() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return 1e9 * static_cast<double>(ts.tv_sec) + static_cast<double>(ts.tv_nsec);
}

template <typename Fn>
double cpu_ns_per_call(size_t n, Fn&& fn) {
  std::vector<double> per_pass;
  for (int r = 0; r < kTimingRepeats; ++r) {
    const double start = thread_cpu_ns();
    for (size_t i = 0; i < n; ++i) fn(i);
    per_pass.push_back((thread_cpu_ns() - start) / static_cast<double>(n));
  }
  return median(per_pass);
}

bool behind(const Camera& cam, const Eigen::Vector3d& p) {
  return (cam.world_from_camera_rotation.transpose() * (p - cam.centre)).z() <= 0.0;
}

void add(const Case& c, const Ray& a, const Ray& b, bool valid, const Eigen::Vector3d& p,
         double sigma, Stats* st) {
  ++st->n;
  if (!valid) return;
  ++st->valid;
  const bool parallel = a.direction.cross(b.direction).norm() == 0.0;
  if (behind(c.cam[0], p) || behind(c.cam[1], p) || parallel) ++st->false_valid;
  const double err = (p - c.cam[0].centre).norm() - c.true_range_m;
  st->sum_err += err;
  st->sum_err2 += err * err;
  st->sum_sigma += sigma;
  if (std::abs(err) <= sigma) ++st->in_1sigma;
}

nlohmann::json method_json(const std::string& name, double ns, double ns_no_cov, const Case& c,
                           double first_order_sigma, const Stats& st) {
  nlohmann::json j;
  j["name"] = name;
  j["ns_per_call"] = ns;
  if (ns_no_cov > 0) j["ns_per_call_without_covariance"] = ns_no_cov;
  const double nv = static_cast<double>(st.valid);
  const nlohmann::json none;  // null where there is nothing to report
  j["range_rmse_m"] = st.valid ? nlohmann::json(std::sqrt(st.sum_err2 / nv)) : none;
  j["range_bias_m"] = st.valid ? nlohmann::json(st.sum_err / nv) : none;
  j["predicted_sigma_m"] = st.valid && st.has_sigma ? nlohmann::json(st.sum_sigma / nv) : none;
  j["first_order_sigma_m"] = first_order_sigma;
  j["coverage_1sigma"] = st.valid && st.has_sigma ? nlohmann::json(st.in_1sigma / nv) : none;
  j["invalid_fraction"] = 1.0 - nv / static_cast<double>(st.n);
  j["false_valid"] = st.false_valid;
  (void)c;
  return j;
}

SuiteResult run(const SuiteArgs& args) {
  const PinToCurrentCpu pin;
  SuiteResult result;
  result.speed_axis = "ns per call (thread CPU time, median of passes)";
  result.error_axis = "range RMSE / first-order sigma (valid results)";
  const size_t n = args.quick ? kQuickTrials : kTrials;
  nlohmann::json cases = nlohmann::json::array();
  double worst_speedup = std::numeric_limits<double>::infinity();
  double worst_speedup_batch = worst_speedup, worst_speedup_batch_no_cov = worst_speedup;
  double worst_speedup_single_vs_batch = worst_speedup, worst_speedup_columns = worst_speedup;
  double worst_rmse_ratio_dev = 0, worst_bias_ratio = 0, min_cov = 1, max_cov = 0;
  double min_cov_all = 1, max_cov_all = 0;
  size_t total_false_valid = 0, opencv_false_valid = 0, total_batch_mismatches = 0;
  uint64_t seed = 1;
  for (const double range : kRangesM) {
    for (const double baseline : kBaselinesM) {
      for (const double sigma : kSigmasRad) {
        const Case c = make_case(range, baseline, sigma);
        const Samples s = make_samples(c, n, seed++);
        const double first_order =
            c.true_range_m * c.true_range_m * std::sqrt(2.0) * sigma / c.b_perp_m;
        const bool goal_case = c.parallax_rad > kGoalParallaxRad;
        nlohmann::json methods = nlohmann::json::array();
        const std::string label = "R=" + std::to_string(static_cast<int>(range)) +
                                  " B=" + std::to_string(baseline).substr(0, 3) +
                                  " s=" + std::to_string(sigma * 1e3).substr(0, 4);
        double mid2_ns = 0, mid2_ns_no_cov = 0, mid2_batch_ns = 0, mid2_batch_ns_no_cov = 0;
        double mid2_columns_ns = 0, mid2_columns_ns_no_cov = 0;

        for (const auto method : {TriangulationMethod::kMid2, TriangulationMethod::kMidpoint,
                                  TriangulationMethod::kDlt}) {
          TriangulationOptions opt;
          opt.method = method;
          TriangulationOptions opt_no_cov = opt;
          opt_no_cov.compute_covariance = false;
          // The DLT oracle is ~100x slower: time it on a subset.
          const size_t timed = method == TriangulationMethod::kDlt ? std::min<size_t>(n, 20000) : n;
          const double ns = cpu_ns_per_call(timed, [&](size_t k) {
            const Triangulation t = core::triangulate(s.a[k], s.b[k], opt);
            do_not_optimize(t.point);
            do_not_optimize(t.range_sigma_m);
          });
          const double ns_no_cov = cpu_ns_per_call(timed, [&](size_t k) {
            const Triangulation t = core::triangulate(s.a[k], s.b[k], opt_no_cov);
            do_not_optimize(t.point);
          });
          // One triangulate_batch() call over the same points / N: the same accounting as
          // OpenCV's batch call below (out[] preallocated, as OpenCV's output after pass 1).
          std::vector<Triangulation> out(n);
          const auto batch_ns = [&](const TriangulationOptions& o) {
            std::vector<double> per_pass;
            for (int rep = 0; rep < kTimingRepeats; ++rep) {
              const double start = thread_cpu_ns();
              core::triangulate_batch<double>(std::span(s.a.data(), timed),
                                              std::span(s.b.data(), timed), out, o);
              do_not_optimize(out.back().point);
              per_pass.push_back((thread_cpu_ns() - start) / static_cast<double>(timed));
            }
            return median(per_pass);
          };
          const double ns_batch = batch_ns(opt);
          const double ns_batch_no_cov = batch_ns(opt_no_cov);
          // The column batch (the default method only): one triangulate_batch() call over the
          // same points as columns / N, results (covariance included) into preallocated columns.
          core::TriangulationColumns columns;
          const auto columns_ns = [&](const TriangulationOptions& o) {
            columns.resize(n);
            std::vector<double> per_pass;
            for (int rep = 0; rep < kTimingRepeats; ++rep) {
              const double start = thread_cpu_ns();
              core::triangulate_batch(s.columns_a, s.columns_b, &columns, o);
              do_not_optimize(columns.range_sigma_m.back());
              per_pass.push_back((thread_cpu_ns() - start) / static_cast<double>(n));
            }
            return median(per_pass);
          };
          Stats st;
          for (size_t k = 0; k < n; ++k) {
            const Triangulation t = core::triangulate(s.a[k], s.b[k], opt);
            add(c, s.a[k], s.b[k], t.valid(), t.point, t.range_sigma_m, &st);
          }
          nlohmann::json j =
              method_json(core::to_string(method), ns, ns_no_cov, c, first_order, st);
          j["ns_per_call_batch"] = ns_batch;
          j["ns_per_call_batch_without_covariance"] = ns_batch_no_cov;
          if (method == TriangulationMethod::kMid2) {
            j["default"] = true;
            mid2_ns = ns;
            mid2_ns_no_cov = ns_no_cov;
            mid2_batch_ns = ns_batch;
            mid2_batch_ns_no_cov = ns_batch_no_cov;
            mid2_columns_ns = columns_ns(opt);
            mid2_columns_ns_no_cov = columns_ns(opt_no_cov);
            j["ns_per_call_batch_columns"] = mid2_columns_ns;
            j["ns_per_call_batch_columns_without_covariance"] = mid2_columns_ns_no_cov;
            // The timed batches' results against the single calls the statistics above come
            // from: pairs whose status differs or whose range or range sigma differs by more
            // than rounding (the accuracy fields hold for the batches only if these are 0).
            core::triangulate_batch<double>(s.a, s.b, out, opt);
            core::triangulate_batch(s.columns_a, s.columns_b, &columns, opt);
            size_t batch_mismatches = 0, columns_mismatches = 0;
            const auto differs = [](const Triangulation& x, const Triangulation& y) {
              const auto near = [](double p, double q) {
                return (std::isnan(p) && std::isnan(q)) ||
                       std::abs(p - q) <= kSameToRounding * std::max(std::abs(p), std::abs(q));
              };
              return x.status != y.status || !near(x.range_m, y.range_m) ||
                     !near(x.range_sigma_m, y.range_sigma_m);
            };
            for (size_t k = 0; k < n; ++k) {
              const Triangulation one = core::triangulate(s.a[k], s.b[k], opt);
              batch_mismatches += differs(out[k], one) ? 1 : 0;
              columns_mismatches += differs(columns.get(k), one) ? 1 : 0;
            }
            j["batch_mismatches_vs_single"] = batch_mismatches;
            j["batch_columns_mismatches_vs_single"] = columns_mismatches;
            total_batch_mismatches += batch_mismatches + columns_mismatches;
            if (st.valid) {
              const double cov = st.in_1sigma / static_cast<double>(st.valid);
              min_cov_all = std::min(min_cov_all, cov);
              max_cov_all = std::max(max_cov_all, cov);
              if (goal_case) {
                const double rmse = std::sqrt(st.sum_err2 / static_cast<double>(st.valid));
                const double bias = st.sum_err / static_cast<double>(st.valid);
                worst_rmse_ratio_dev =
                    std::max(worst_rmse_ratio_dev, std::abs(rmse / first_order - 1));
                worst_bias_ratio = std::max(worst_bias_ratio, std::abs(bias) / first_order);
                min_cov = std::min(min_cov, cov);
                max_cov = std::max(max_cov, cov);
              }
            }
          }
          total_false_valid += st.false_valid;
          if (st.valid) {
            result.points.push_back(
                {core::to_string(method), label, ns,
                 std::sqrt(st.sum_err2 / static_cast<double>(st.valid)) / first_order});
          }
          methods.push_back(j);
        }

        // OpenCV: batch call over all points (its fastest use), and single calls on a subset.
        cv::Mat proj[2];
        for (int i = 0; i < 2; ++i) {
          const Eigen::Matrix3d r_cw = c.cam[i].world_from_camera_rotation.transpose();
          const Eigen::Vector3d t_cw = -r_cw * c.cam[i].centre;
          proj[i].create(3, 4, CV_64F);
          for (int row = 0; row < 3; ++row) {
            for (int col = 0; col < 3; ++col) proj[i].at<double>(row, col) = r_cw(row, col);
            proj[i].at<double>(row, 3) = t_cw(row);
          }
        }
        cv::Mat homogeneous;
        std::vector<double> batch_ns;
        for (int rep = 0; rep < kTimingRepeats; ++rep) {
          const double start = thread_cpu_ns();
          cv::triangulatePoints(proj[0], proj[1], s.pts[0], s.pts[1], homogeneous);
          batch_ns.push_back((thread_cpu_ns() - start) / static_cast<double>(n));
        }
        const double cv_ns = median(batch_ns);
        const size_t singles = std::min(n, kOpenCvSingleCalls);
        const double cv_single_ns = cpu_ns_per_call(singles, [&](size_t k) {
          cv::Mat out;
          cv::triangulatePoints(proj[0], proj[1], s.pts[0].col(static_cast<int>(k)),
                                s.pts[1].col(static_cast<int>(k)), out);
          do_not_optimize(out.data);
        });
        Stats cv_st;
        cv_st.has_sigma = false;
        homogeneous.convertTo(homogeneous, CV_64F);
        for (size_t k = 0; k < n; ++k) {
          const int col = static_cast<int>(k);
          const double w = homogeneous.at<double>(3, col);
          const Eigen::Vector3d x(homogeneous.at<double>(0, col) / w,
                                  homogeneous.at<double>(1, col) / w,
                                  homogeneous.at<double>(2, col) / w);
          // OpenCV reports no validity: every finite point counts as "valid".
          add(c, s.a[k], s.b[k], x.allFinite(), x, 0.0, &cv_st);
        }
        nlohmann::json cvj =
            method_json("opencv_triangulatePoints", cv_ns, 0, c, first_order, cv_st);
        cvj["ns_per_call_single_point"] = cv_single_ns;
        methods.push_back(cvj);
        opencv_false_valid += cv_st.false_valid;
        if (cv_st.valid) {
          result.points.push_back(
              {"opencv_triangulatePoints", label, cv_ns,
               std::sqrt(cv_st.sum_err2 / static_cast<double>(cv_st.valid)) / first_order});
        }
        // Speed-ups of the default method, like against like: one call per point against
        // OpenCV's one call per point, and one batch call against OpenCV's one batch call (per
        // point), each with and without our covariance (OpenCV computes none). Also our single
        // call against OpenCV's batch (the most favourable comparison for OpenCV).
        methods[0]["speedup_vs_opencv_single"] = cv_single_ns / mid2_ns;
        methods[0]["speedup_vs_opencv_batch"] = cv_ns / mid2_batch_ns;
        methods[0]["speedup_single_vs_opencv_batch"] = cv_ns / mid2_ns;
        methods[0]["speedup_vs_opencv_single_without_covariance"] = cv_single_ns / mid2_ns_no_cov;
        methods[0]["speedup_vs_opencv_batch_without_covariance"] = cv_ns / mid2_batch_ns_no_cov;
        // The column batch against OpenCV's batch (its input is columns too: 2 x N per camera).
        methods[0]["speedup_columns_vs_opencv_batch"] = cv_ns / mid2_columns_ns;
        methods[0]["speedup_columns_vs_opencv_batch_without_covariance"] =
            cv_ns / mid2_columns_ns_no_cov;
        worst_speedup_columns = std::min(worst_speedup_columns, cv_ns / mid2_columns_ns);
        worst_speedup = std::min(worst_speedup, cv_single_ns / mid2_ns);
        worst_speedup_batch = std::min(worst_speedup_batch, cv_ns / mid2_batch_ns);
        worst_speedup_batch_no_cov =
            std::min(worst_speedup_batch_no_cov, cv_ns / mid2_batch_ns_no_cov);
        worst_speedup_single_vs_batch = std::min(worst_speedup_single_vs_batch, cv_ns / mid2_ns);

        nlohmann::json cj;
        cj["range_m"] = range;
        cj["baseline_m"] = baseline;
        cj["sigma_mrad"] = sigma * 1e3;
        cj["trials"] = n;
        cj["parallax_deg"] = core::rad_to_deg(c.parallax_rad);
        cj["goal_case"] = goal_case;
        cj["methods"] = methods;
        cases.push_back(cj);
      }
    }
  }
  // Gimbal inverse kinematics (used by the benchmark geometry above and by the 100 Hz control
  // cycle): point_along / point_at per call, on a gimbal with realistic offsets and a 0.2 m camera
  // offset, towards targets 20 m .. 2 km away in every direction, `current` a few degrees off.
  nlohmann::json gimbal;
  {
    core::GimbalOffsets o;
    o.pan_zero_rad = 0.014;
    o.tilt_zero_rad = -0.005;
    o.pan_axis_tilt_x_rad = 0.001;
    o.pan_axis_tilt_y_rad = -0.0007;
    o.tilt_axis_skew_rad = 0.0005;
    o.camera_offset_m = Eigen::Vector3d(0.05, 0.2, 0.1);
    o.camera_roll_rad = 0.0035;
    o.camera_pitch_rad = 0.002;
    o.camera_yaw_rad = -0.003;
    Eigen::Isometry3d base = Eigen::Isometry3d::Identity();
    base.translation() = Eigen::Vector3d(3.0, -1.0, 8.0);
    const core::GimbalKinematics g(base, o);
    constexpr size_t kGimbalCalls = 2000;
    std::mt19937_64 rng(99);
    std::uniform_real_distribution<double> az(-3.1, 3.1), el(-0.7, 0.7), lr(std::log(20.0),
                                                                            std::log(2000.0));
    std::vector<Eigen::Vector3d> points(kGimbalCalls);
    std::vector<core::JointAngles> currents(kGimbalCalls);
    for (size_t k = 0; k < kGimbalCalls; ++k) {
      const double a = az(rng), e = el(rng);
      points[k] = base.translation() + std::exp(lr(rng)) * core::direction_from_az_el(a, e);
      currents[k] = {a + 0.05, e - 0.03};
    }
    size_t not_ok = 0;
    const double at_ns = cpu_ns_per_call(kGimbalCalls, [&](size_t k) {
      const core::InverseResult r = g.point_at(points[k], currents[k]);
      not_ok += r.ok() ? 0 : 1;
      do_not_optimize(r.joints.pan_rad);
    });
    const double along_ns = cpu_ns_per_call(kGimbalCalls, [&](size_t k) {
      const core::InverseResult r = g.point_along(points[k] - base.translation(), currents[k]);
      do_not_optimize(r.joints.pan_rad);
    });
    double worst_error = 0.0;
    for (size_t k = 0; k < kGimbalCalls; ++k) {
      worst_error = std::max(worst_error, g.point_at(points[k], currents[k]).pointing_error_rad);
    }
    gimbal["point_at_ns_per_call"] = at_ns;
    gimbal["point_along_ns_per_call"] = along_ns;
    gimbal["point_at_max_pointing_error_rad"] = worst_error;
    gimbal["point_at_not_ok"] = not_ok;
    gimbal["calls"] = kGimbalCalls;
    result.points.push_back({"gimbal_point_at", "offsets 0.2 m", at_ns, worst_error});
  }
  result.json["suite"] = "triangulation";
  result.json["cases"] = cases;
  result.json["gimbal_inverse"] = gimbal;
  nlohmann::json summary;
  summary["default_method"] = "mid2";
  summary["min_speedup_vs_opencv_single"] = worst_speedup;
  summary["min_speedup_vs_opencv_batch"] = worst_speedup_batch;
  summary["min_speedup_vs_opencv_batch_without_covariance"] = worst_speedup_batch_no_cov;
  summary["min_speedup_single_vs_opencv_batch"] = worst_speedup_single_vs_batch;
  summary["min_speedup_columns_vs_opencv_batch"] = worst_speedup_columns;
  summary["timing"] =
      "thread CPU time, median of 3 passes; ours ns_per_call: one triangulate() call per point "
      "(with covariance unless said), ns_per_call_batch: one triangulate_batch() call over all "
      "points / N, ns_per_call_batch_columns: one triangulate_batch() call over all points as "
      "RayColumns into TriangulationColumns (covariance included) / N; opencv ns_per_call: one "
      "batch call over all points / N, ns_per_call_single_point: one call per point. "
      "speedup_vs_opencv_single: single against single; speedup_vs_opencv_batch: batch against "
      "batch; speedup_columns_vs_opencv_batch: column batch against OpenCV's batch. The suite "
      "runs on one CPU (pinned_cpu; null if the kernel refused)";
  summary["pinned_cpu"] = pinned_cpu_json(pin);
  summary["goal_cases"] = "parallax > 0.5 deg";
  summary["max_abs_rmse_over_first_order_minus_1"] = worst_rmse_ratio_dev;
  summary["max_abs_bias_over_first_order_sigma"] = worst_bias_ratio;
  summary["coverage_1sigma_min_goal_cases"] = min_cov;
  summary["coverage_1sigma_max_goal_cases"] = max_cov;
  summary["coverage_1sigma_min_all_cases"] = min_cov_all;
  summary["coverage_1sigma_max_all_cases"] = max_cov_all;
  summary["coverage_1sigma_gaussian"] = kOneSigmaCoverage;
  summary["false_valid_total_ours"] = total_false_valid;
  summary["batch_mismatches_vs_single_total"] = total_batch_mismatches;
  summary["false_valid_total_opencv"] = opencv_false_valid;
  summary["plot_error"] = "range_rmse_m / first_order_sigma_m";
  result.json["summary"] = summary;
  return result;
}

}  // namespace

PTZ_BENCH_SUITE("triangulation",
                "two-ray triangulation: accuracy, sigma honesty, validity, speed vs OpenCV", run);

}  // namespace ptz::bench
