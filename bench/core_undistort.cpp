// Suite `undistort`: unprojection of every pixel of a 640x480 image, ptztrack's solver against
// OpenCV's cv::undistortPoints (5 fixed iterations, measured in the same run), per test lens.
//
// Per lens and method: ns_per_point (median over passes of the whole grid), round trip
// (unproject, then project with the lens's forward model) max and mean over the pixels the method
// did not reject, and failed_fraction (pixels the method reports as not invertible). OpenCV never
// reports a failure, so its figures cover every pixel; `max_roundtrip_px_where_invertible` gives
// its error on the pixels where ptztrack says the model is invertible, for a like-for-like figure.
//
// Lenses: fx = fy = 500 px, principal point at the image centre, k1 = -0.4 ... +0.4 with k2, k3,
// p1, p2 of real-lens size; a k1 = -0.4 lens without k2 whose radial map folds inside the image;
// the real lens of ../shared/data/opencv-chessboard fitted here with cv::calibrateCamera; and a
// 165 deg Kannala-Brandt wide-angle lens (ptztrack only). See docs/camera-models.md.
#include <chrono>
#include <cmath>
#include <filesystem>
#include <memory>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "bench/bench.hpp"
#include "core/camera.hpp"

namespace {

using ptz::bench::pinned_cpu_json;
using ptz::bench::PinToCurrentCpu;
using ptz::bench::SuiteArgs;
using ptz::bench::SuiteResult;
using ptz::core::BrownConrady;
using ptz::core::CameraModel;
using ptz::core::Pinhole;
using ptz::core::UnprojectResult;

constexpr int kWidth = 640;
constexpr int kHeight = 480;
constexpr double kFocalPx = 500.0;
constexpr int kPasses = 9;
constexpr int kQuickPasses = 2;
constexpr int kQuickGridStep = 4;  // --quick: every 4th pixel in each direction
// Plot floor: a round trip of exactly 0 would vanish from a log axis.
constexpr double kErrorFloorPx = 1e-9;
// Chessboard of ../shared/data/opencv-chessboard: 9x6 inner corners, unit squares.
const cv::Size kBoardSize(9, 6);

struct BrownConradyLens {
  std::string name;
  Pinhole pinhole;
  BrownConrady distortion;
};

struct Stats {
  double ns_per_point = 0.0;
  double max_px = 0.0;
  double sum_px = 0.0;
  size_t counted = 0;
  size_t failed = 0;
  size_t no_convergence = 0;
  double mean_px() const { return counted ? sum_px / static_cast<double>(counted) : 0.0; }
};

std::vector<Eigen::Vector2d> pixel_grid(int step) {
  std::vector<Eigen::Vector2d> grid;
  for (int v = 0; v < kHeight; v += step) {
    for (int u = 0; u < kWidth; u += step) grid.emplace_back(u, v);
  }
  return grid;
}

// ns per point of one pass of `fn` over n points.
template <typename Fn>
double time_pass(size_t n, Fn&& fn) {
  const auto start = std::chrono::steady_clock::now();
  fn();
  const auto stop = std::chrono::steady_clock::now();
  return std::chrono::duration<double, std::nano>(stop - start).count() / static_cast<double>(n);
}

// Unprojects the grid through the CameraModel interface (how the daemon calls it).
void unproject_all(const CameraModel& camera, const std::vector<Eigen::Vector2d>& grid,
                   std::vector<UnprojectResult>* results) {
  for (size_t i = 0; i < grid.size(); ++i) (*results)[i] = camera.unproject(grid[i]);
  ptz::bench::do_not_optimize(results->data());
}

// Round-trip statistics of our results.
Stats ptztrack_stats(const CameraModel& camera, const std::vector<Eigen::Vector2d>& grid,
                     const std::vector<UnprojectResult>& results) {
  Stats stats;
  for (size_t i = 0; i < grid.size(); ++i) {
    const UnprojectResult& r = results[i];
    if (!r.ok()) {
      ++stats.failed;
      if (r.status == ptz::core::UnprojectStatus::kNoConvergence) ++stats.no_convergence;
      continue;
    }
    const auto back = camera.project(r.dir_in_camera);
    // A direction the model itself cannot project back is a failed round trip, counted as such.
    const double error = back ? (*back - grid[i]).norm() : std::numeric_limits<double>::infinity();
    stats.max_px = std::max(stats.max_px, error);
    stats.sum_px += error;
    ++stats.counted;
  }
  return stats;
}

nlohmann::json method_json(const std::string& name, const Stats& s, size_t n) {
  return {{"name", name},
          {"ns_per_point", s.ns_per_point},
          {"max_roundtrip_px", s.max_px},
          {"mean_roundtrip_px", s.mean_px()},
          {"failed_fraction", static_cast<double>(s.failed) / static_cast<double>(n)}};
}

nlohmann::json run_brown_conrady(const BrownConradyLens& lens,
                                 const std::vector<Eigen::Vector2d>& grid, int passes,
                                 SuiteResult* out) {
  const ptz::core::BrownConradyCamera concrete(kWidth, kHeight, lens.pinhole, lens.distortion);
  const std::unique_ptr<CameraModel> camera = concrete.clone();
  std::vector<UnprojectResult> ours_results(grid.size());

  // OpenCV: the same pixels as one Nx1 CV_64FC2 array, default criteria (5 iterations).
  cv::Mat src(static_cast<int>(grid.size()), 1, CV_64FC2), dst;
  for (size_t i = 0; i < grid.size(); ++i) {
    src.at<cv::Vec2d>(static_cast<int>(i)) = cv::Vec2d(grid[i].x(), grid[i].y());
  }
  const Pinhole& k = lens.pinhole;
  const cv::Matx33d camera_matrix(k.fx, k.skew, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0);
  const BrownConrady& d = lens.distortion;
  const cv::Matx<double, 1, 5> dist_coeffs(d.k1, d.k2, d.p1, d.p2, d.k3);
  // Passes alternate between the two methods so that load from other processes hits both alike.
  std::vector<double> ours_ns, cv_ns;
  for (int pass = 0; pass < passes; ++pass) {
    ours_ns.push_back(time_pass(grid.size(), [&] { unproject_all(*camera, grid, &ours_results); }));
    cv_ns.push_back(
        time_pass(grid.size(), [&] { cv::undistortPoints(src, dst, camera_matrix, dist_coeffs); }));
  }
  Stats ours = ptztrack_stats(*camera, grid, ours_results);
  ours.ns_per_point = ptz::bench::median(ours_ns);
  Stats cv_stats;
  cv_stats.ns_per_point = ptz::bench::median(cv_ns);
  double cv_max_where_invertible = 0.0;
  for (size_t i = 0; i < grid.size(); ++i) {
    const cv::Vec2d n = dst.at<cv::Vec2d>(static_cast<int>(i));
    if (!std::isfinite(n[0]) || !std::isfinite(n[1])) {
      ++cv_stats.failed;
      continue;
    }
    // Forward model as cv::projectPoints evaluates it (no validity limit: OpenCV has none).
    double xd, yd, u, v;
    ptz::core::distort_brown_conrady(d, n[0], n[1], &xd, &yd);
    ptz::core::apply_pinhole(k, xd, yd, &u, &v);
    const double error = std::hypot(u - grid[i].x(), v - grid[i].y());
    cv_stats.max_px = std::max(cv_stats.max_px, error);
    cv_stats.sum_px += error;
    ++cv_stats.counted;
    if (ours_results[i].ok()) cv_max_where_invertible = std::max(cv_max_where_invertible, error);
  }

  nlohmann::json ours_json = method_json("ptztrack", ours, grid.size());
  ours_json["default"] = true;
  ours_json["no_convergence_fraction"] =
      static_cast<double>(ours.no_convergence) / static_cast<double>(grid.size());
  ours_json["time_ratio_to_opencv"] = ours.ns_per_point / cv_stats.ns_per_point;
  nlohmann::json cv_json = method_json("opencv_undistortPoints", cv_stats, grid.size());
  cv_json["max_roundtrip_px_where_invertible"] = cv_max_where_invertible;
  out->points.push_back(
      {"ptztrack", lens.name, ours.ns_per_point, std::max(ours.max_px, kErrorFloorPx)});
  out->points.push_back({"opencv_undistortPoints", lens.name, cv_stats.ns_per_point,
                         std::max(cv_stats.max_px, kErrorFloorPx)});
  return {{"lens", lens.name},
          {"width", kWidth},
          {"height", kHeight},
          {"model", "brown_conrady"},
          {"fx", k.fx},
          {"fy", k.fy},
          {"cx", k.cx},
          {"cy", k.cy},
          {"k1", d.k1},
          {"k2", d.k2},
          {"k3", d.k3},
          {"p1", d.p1},
          {"p2", d.p2},
          {"max_radius2", concrete.max_radius2()},
          {"points", grid.size()},
          {"methods", {ours_json, cv_json}}};
}

// The real lens: cv::calibrateCamera on the chessboard views (nullopt when the data are absent).
std::optional<BrownConradyLens> calibrate_real_lens(const std::string& data_dir,
                                                    std::string* note) {
  const std::filesystem::path folder = std::filesystem::path(data_dir) / "opencv-chessboard";
  if (!std::filesystem::is_directory(folder)) {
    *note = "skipped: " + folder.string() + " not found";
    return std::nullopt;
  }
  std::vector<cv::Point3f> board;
  for (int row = 0; row < kBoardSize.height; ++row) {
    for (int col = 0; col < kBoardSize.width; ++col) board.emplace_back(col, row, 0.0f);
  }
  std::vector<std::vector<cv::Point3f>> object_points;
  std::vector<std::vector<cv::Point2f>> image_points;
  cv::Size image_size;
  std::vector<std::filesystem::path> files;
  for (const auto& entry : std::filesystem::directory_iterator(folder)) {
    if (entry.path().extension() == ".jpg") files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  for (const auto& file : files) {
    const cv::Mat image = cv::imread(file.string(), cv::IMREAD_GRAYSCALE);
    if (image.empty()) continue;
    image_size = image.size();
    std::vector<cv::Point2f> corners;
    if (!cv::findChessboardCorners(image, kBoardSize, corners)) continue;
    cv::cornerSubPix(image, corners, cv::Size(11, 11), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 0.01));
    image_points.push_back(corners);
    object_points.push_back(board);
  }
  if (image_points.size() < 3) {
    *note = "skipped: chessboard found in fewer than 3 views";
    return std::nullopt;
  }
  cv::Mat camera_matrix, dist_coeffs;
  std::vector<cv::Mat> rvecs, tvecs;
  const double rms = cv::calibrateCamera(object_points, image_points, image_size, camera_matrix,
                                         dist_coeffs, rvecs, tvecs);
  *note = "cv::calibrateCamera on " + std::to_string(image_points.size()) + " views, rms " +
          std::to_string(rms) + " px";
  BrownConradyLens lens;
  lens.name = "opencv-chessboard (real)";
  lens.pinhole = {camera_matrix.at<double>(0, 0), camera_matrix.at<double>(1, 1),
                  camera_matrix.at<double>(0, 2), camera_matrix.at<double>(1, 2),
                  camera_matrix.at<double>(0, 1)};
  const auto c = [&](int i) { return dist_coeffs.at<double>(i); };
  lens.distortion = {c(0), c(1), c(4), c(2), c(3)};
  return lens;
}

nlohmann::json run_kannala_brandt(const std::vector<Eigen::Vector2d>& grid, int passes,
                                  SuiteResult* out) {
  // 165 deg diagonal field of view: the image corner (400 px off centre) at 82.5 deg.
  const ptz::core::KannalaBrandt d{0.02, -0.005, 0.001, -2e-4};
  const double focal = 271.0;
  const Pinhole k{focal, focal, 319.5, 239.5, 0.0};
  const ptz::core::KannalaBrandtCamera concrete(kWidth, kHeight, k, d);
  const std::unique_ptr<CameraModel> camera = concrete.clone();
  std::vector<UnprojectResult> results(grid.size());
  std::vector<double> ns;
  for (int pass = 0; pass < passes; ++pass) {
    ns.push_back(time_pass(grid.size(), [&] { unproject_all(*camera, grid, &results); }));
  }
  Stats ours = ptztrack_stats(*camera, grid, results);
  ours.ns_per_point = ptz::bench::median(ns);
  const std::string name = "kannala-brandt 165deg";
  out->points.push_back(
      {"ptztrack", name, ours.ns_per_point, std::max(ours.max_px, kErrorFloorPx)});
  nlohmann::json ours_json = method_json("ptztrack", ours, grid.size());
  ours_json["default"] = true;
  return {{"lens", name},
          {"width", kWidth},
          {"height", kHeight},
          {"model", "kannala_brandt"},
          {"fx", k.fx},
          {"fy", k.fy},
          {"cx", k.cx},
          {"cy", k.cy},
          {"k1", d.k1},
          {"k2", d.k2},
          {"k3", d.k3},
          {"k4", d.k4},
          {"max_theta_deg", concrete.max_theta() * 180.0 / M_PI},
          {"points", grid.size()},
          {"methods", {ours_json}}};
}

SuiteResult run_undistort(const SuiteArgs& args) {
  const PinToCurrentCpu pin;  // ours and OpenCV's per-point times from one core
  cv::setNumThreads(1);  // single-threaded, like ours (undistortPoints is serial anyway)
  const int passes = args.quick ? kQuickPasses : kPasses;
  const std::vector<Eigen::Vector2d> grid = pixel_grid(args.quick ? kQuickGridStep : 1);
  const Pinhole centred{kFocalPx, kFocalPx, 0.5 * (kWidth - 1), 0.5 * (kHeight - 1), 0.0};
  std::vector<BrownConradyLens> lenses = {
      {"k1=-0.4", centred, {-0.4, 0.16, -0.02, 8e-4, -6e-4}},
      {"k1=-0.2", centred, {-0.2, 0.04, 0.0, 5e-4, -3e-4}},
      {"k1=0", centred, {0.0, 0.01, 0.0, 2e-4, 1e-4}},
      {"k1=+0.2", centred, {0.2, 0.08, 0.0, -4e-4, 3e-4}},
      {"k1=+0.4", centred, {0.4, -0.1, 0.05, -6e-4, 5e-4}},
      {"k1=-0.4,k2=0 (folds)", centred, {-0.4, 0.0, 0.0, 1e-3, -5e-4}},
  };
  std::string real_note;
  if (auto real = calibrate_real_lens(args.data_dir, &real_note)) lenses.push_back(*real);

  SuiteResult result;
  result.speed_axis = "ns per point";
  result.error_axis = "max round-trip error (px)";
  nlohmann::json lens_json = nlohmann::json::array();
  for (const auto& lens : lenses)
    lens_json.push_back(run_brown_conrady(lens, grid, passes, &result));
  lens_json.push_back(run_kannala_brandt(grid, passes, &result));
  result.json = {{"suite", "undistort"},
                 {"grid_step_px", args.quick ? kQuickGridStep : 1},
                 {"passes", passes},
                 {"real_lens", real_note},
                 {"pinned_cpu", pinned_cpu_json(pin)},
                 {"lenses", lens_json}};
  return result;
}

}  // namespace

PTZ_BENCH_SUITE("undistort",
                "unproject every pixel of 640x480 for k1 -0.4..+0.4, a real and a 165 deg lens; "
                "ptztrack vs cv::undistortPoints",
                run_undistort);
