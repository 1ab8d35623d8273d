#include "calibration/intrinsics_session.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "calibration/json_reader.hpp"
#include "calibration/plot.hpp"
#include "calibration/session_common.hpp"

namespace ptz::calibration {
namespace {

constexpr int kCoverageCols = 16, kCoverageRows = 10;

std::vector<std::string> list_images(const std::string& dir) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    throw SessionError("intrinsics: --images " + dir + ": not a folder");
  }
  std::vector<std::string> files;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    if (!e.is_regular_file()) continue;
    std::string ext = e.path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
    if (ext == ".png" || ext == ".jpg" || ext == ".jpeg" || ext == ".bmp" || ext == ".tif" ||
        ext == ".tiff") {
      files.push_back(e.path().string());
    }
  }
  std::sort(files.begin(), files.end());
  return files;
}

cv::Ptr<cv::aruco::Dictionary> dictionary_by_name(const std::string& name) {
  static const std::pair<const char*, cv::aruco::PREDEFINED_DICTIONARY_NAME> kNames[] = {
      {"DICT_4X4_50", cv::aruco::DICT_4X4_50},   {"DICT_4X4_100", cv::aruco::DICT_4X4_100},
      {"DICT_5X5_50", cv::aruco::DICT_5X5_50},   {"DICT_5X5_100", cv::aruco::DICT_5X5_100},
      {"DICT_6X6_50", cv::aruco::DICT_6X6_50},   {"DICT_6X6_100", cv::aruco::DICT_6X6_100},
      {"DICT_6X6_250", cv::aruco::DICT_6X6_250}, {"DICT_7X7_100", cv::aruco::DICT_7X7_100}};
  for (const auto& [n, id] : kNames) {
    if (name == n) return cv::aruco::getPredefinedDictionary(id);
  }
  throw SessionError("intrinsics: --dictionary " + name + ": unknown ArUco dictionary");
}

}  // namespace

void IntrinsicsOptions::check() const {
  if (images_dir.empty()) throw SessionError("intrinsics: --images is required");
  if (out_dir.empty()) throw SessionError("intrinsics: --out is required");
  if (board_cols < 2 || board_rows < 2) {
    throw SessionError("intrinsics: --board " + std::to_string(board_cols) + "x" +
                       std::to_string(board_rows) + ": needs at least 2x2");
  }
  if (!(square_size > 0) || !std::isfinite(square_size)) {
    throw SessionError("intrinsics: --square must be a positive number");
  }
  if (min_views < 3) throw SessionError("intrinsics: min_views must be >= 3");
}

core::Pinhole IntrinsicsResult::pinhole() const {
  core::Pinhole p;
  p.fx = camera_matrix.at<double>(0, 0);
  p.fy = camera_matrix.at<double>(1, 1);
  p.cx = camera_matrix.at<double>(0, 2);
  p.cy = camera_matrix.at<double>(1, 2);
  p.skew = camera_matrix.at<double>(0, 1);
  return p;
}

core::BrownConrady IntrinsicsResult::distortion() const {
  core::BrownConrady d;
  auto at = [&](int i) {
    return i < static_cast<int>(dist_coeffs.total()) ? dist_coeffs.at<double>(i) : 0.0;
  };
  d.k1 = at(0), d.k2 = at(1), d.p1 = at(2), d.p2 = at(3), d.k3 = at(4);
  return d;
}

bool detect_chessboard(const cv::Mat& gray, cv::Size pattern, cv::Size subpix_window,
                       std::vector<cv::Point2f>* corners, std::string* reason) {
  corners->clear();
  const bool found = cv::findChessboardCorners(
      gray, pattern, *corners,
      cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE | cv::CALIB_CB_FAST_CHECK);
  if (!found) {
    *reason = "no " + std::to_string(pattern.width) + "x" + std::to_string(pattern.height) +
              " chessboard found";
    return false;
  }
  cv::cornerSubPix(gray, *corners, subpix_window, cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 0.01));
  return true;
}

void write_intrinsics_yaml(const std::string& path, const cv::Mat& camera_matrix,
                           const cv::Mat& dist_coeffs, int width, int height,
                           const cv::Mat& std_deviations) {
  // FileStorage cannot write atomically itself: write to memory, then write_file_atomic.
  cv::FileStorage fs(".yaml", cv::FileStorage::WRITE | cv::FileStorage::MEMORY);
  fs << "image_width" << width << "image_height" << height << "camera_matrix" << camera_matrix
     << "distortion_coefficients" << dist_coeffs;
  if (!std_deviations.empty()) {
    cv::Mat row = std_deviations.reshape(1, 1);
    fs << "std_deviations_intrinsics" << row(cv::Range::all(), cv::Range(0, std::min(9, row.cols)));
  }
  write_file_atomic(path, fs.releaseAndGetString());
}

IntrinsicsFile read_intrinsics_yaml(const std::string& path) {
  auto shortest = [](double v) {  // 1e+07, 1e-06: the bound as the reader states it
    std::ostringstream o;
    o << v;
    return o.str();
  };
  cv::FileStorage fs;
  try {
    if (!fs.open(path, cv::FileStorage::READ)) throw SessionError(path + ": cannot open");
  } catch (const cv::Exception& e) {
    throw SessionError(path + ": not OpenCV FileStorage: " + e.what());
  }
  // Each key read on its own: OpenCV's own errors for a damaged node name neither file nor key.
  auto node = [&](const char* key) {
    cv::FileNode n;
    try {
      n = fs[key];
    } catch (const cv::Exception& e) {
      throw SessionError(path + ": " + key + ": not readable (" + e.err + ")");
    }
    if (n.empty()) throw SessionError(path + ": " + key + ": missing");
    return n;
  };
  auto matrix = [&](const char* key) {
    cv::Mat m;
    try {
      node(key) >> m;
    } catch (const cv::Exception& e) {
      throw SessionError(path + ": " + key + ": not a matrix (" + e.err + ")");
    }
    if (m.empty() || m.channels() != 1) throw SessionError(path + ": " + key + ": not a matrix");
    m.convertTo(m, CV_64F);
    for (int i = 0; i < static_cast<int>(m.total()); ++i) {
      if (!std::isfinite(m.at<double>(i))) {
        throw SessionError(path + ": " + key + "[" + std::to_string(i) + "]: not finite");
      }
    }
    return m;
  };
  auto size = [&](const char* key) {
    const cv::FileNode n = node(key);
    // An integer, or a real with an integral value (another tool's "1280.").
    const double v = n.isInt() || n.isReal() ? static_cast<double>(n) : 0.0;
    if (!(v >= 1 && v <= JsonReader::kMaxImageSide && v == std::floor(v))) {
      throw SessionError(path + ": " + key + ": not an integer in [1, " +
                         std::to_string(JsonReader::kMaxImageSide) + "]");
    }
    return static_cast<int>(v);
  };
  IntrinsicsFile f;
  const cv::Mat k = matrix("camera_matrix");
  const cv::Mat d = matrix("distortion_coefficients");
  f.width = size("image_width");
  f.height = size("image_height");
  if (k.rows != 3 || k.cols != 3) throw SessionError(path + ": camera_matrix: not 3x3");
  // [fx s cx; 0 fy cy; 0 0 1] in the plausible ranges of every calibration document
  // (calibration/json_reader.hpp): damage that leaves numbers is refused, not read.
  if (k.at<double>(1, 0) != 0 || k.at<double>(2, 0) != 0 || k.at<double>(2, 1) != 0 ||
      k.at<double>(2, 2) != 1) {
    throw SessionError(path + ": camera_matrix: not [fx s cx; 0 fy cy; 0 0 1]");
  }
  f.pinhole = {k.at<double>(0, 0), k.at<double>(1, 1), k.at<double>(0, 2), k.at<double>(1, 2),
               k.at<double>(0, 1)};
  const core::Pinhole& ph = f.pinhole;
  constexpr double kMinF = JsonReader::kMinFocalPx, kMaxF = JsonReader::kMaxFocalPx;
  if (!(ph.fx >= kMinF && ph.fx <= kMaxF && ph.fy >= kMinF && ph.fy <= kMaxF)) {
    throw SessionError(path + ": camera_matrix: focal lengths outside [" + shortest(kMinF) + ", " +
                       shortest(kMaxF) + "] px");
  }
  if (!(ph.cx >= -f.width && ph.cx <= 2.0 * f.width && ph.cy >= -f.height &&
        ph.cy <= 2.0 * f.height)) {
    throw SessionError(path +
                       ": camera_matrix: principal point beyond one image size of the image");
  }
  if (!(std::abs(ph.skew) <= JsonReader::kMaxSkewPx)) {
    throw SessionError(path + ": camera_matrix: skew beyond " + shortest(JsonReader::kMaxSkewPx) +
                       " px");
  }
  // OpenCV's models have 4, 5, 8, 12 or 14 coefficients; ours reads the first five.
  if (d.total() < 4) {
    throw SessionError(path + ": distortion_coefficients: fewer than 4 values (k1 k2 p1 p2)");
  }
  for (int i = 0; i < static_cast<int>(d.total()); ++i) {
    if (!(std::abs(d.at<double>(i)) <= JsonReader::kMaxDistortion)) {
      throw SessionError(path + ": distortion_coefficients[" + std::to_string(i) + "]: beyond +-" +
                         shortest(JsonReader::kMaxDistortion));
    }
  }
  auto at = [&](int i) { return i < static_cast<int>(d.total()) ? d.at<double>(i) : 0.0; };
  f.distortion.k1 = at(0), f.distortion.k2 = at(1), f.distortion.p1 = at(2);
  f.distortion.p2 = at(3), f.distortion.k3 = at(4);
  if (fs.root().isMap() && !fs["std_deviations_intrinsics"].empty()) {
    const cv::Mat s = matrix("std_deviations_intrinsics");
    if (s.total() < 4) {
      throw SessionError(path + ": std_deviations_intrinsics: fewer than 4 values (fx fy cx cy)");
    }
    std::array<double, 9> sigma{};
    for (int i = 0; i < 9; ++i) {
      sigma[static_cast<size_t>(i)] = i < static_cast<int>(s.total()) ? s.at<double>(i) : 0.0;
      if (!(sigma[static_cast<size_t>(i)] >= 0 && sigma[static_cast<size_t>(i)] <= 1e7)) {
        throw SessionError(path + ": std_deviations_intrinsics[" + std::to_string(i) +
                           "]: not a finite value in [0, 1e7]");
      }
    }
    f.sigma = sigma;
  }
  return f;
}

IntrinsicsResult run_intrinsics_session(const IntrinsicsOptions& o) {
  o.check();
  const std::vector<std::string> files = list_images(o.images_dir);
  if (files.empty()) {
    throw SessionError("intrinsics: --images " + o.images_dir +
                       ": no image files (png/jpg/bmp/tif)");
  }
  IntrinsicsResult r;
  const cv::Size pattern(o.board_cols, o.board_rows);
  std::vector<cv::Point3f> board;
  for (int y = 0; y < o.board_rows; ++y)
    for (int x = 0; x < o.board_cols; ++x)
      board.emplace_back(static_cast<float>(x * o.square_size),
                         static_cast<float>(y * o.square_size), 0.f);

  cv::Ptr<cv::aruco::CharucoBoard> charuco;
  if (o.board == BoardKind::kCharuco) {
    const double marker = o.charuco_marker_size > 0 ? o.charuco_marker_size : 0.7 * o.square_size;
    charuco = cv::aruco::CharucoBoard::create(
        o.board_cols, o.board_rows, static_cast<float>(o.square_size), static_cast<float>(marker),
        dictionary_by_name(o.charuco_dictionary));
  }

  for (const auto& file : files) {
    ViewResult v;
    v.file = std::filesystem::path(file).filename().string();
    const cv::Mat gray = cv::imread(file, cv::IMREAD_GRAYSCALE);
    if (gray.empty()) {
      v.reason = "cannot read the image";
      r.views.push_back(v);
      continue;
    }
    if (r.width == 0) {
      r.width = gray.cols;
      r.height = gray.rows;
    } else if (gray.cols != r.width || gray.rows != r.height) {
      v.reason = "size " + std::to_string(gray.cols) + "x" + std::to_string(gray.rows) +
                 " differs from the first view's " + std::to_string(r.width) + "x" +
                 std::to_string(r.height);
      r.views.push_back(v);
      continue;
    }
    std::vector<cv::Point2f> corners;
    std::vector<cv::Point3f> object;
    if (o.board == BoardKind::kChessboard) {
      if (!detect_chessboard(gray, pattern, o.subpix_window, &corners, &v.reason)) {
        r.views.push_back(v);
        continue;
      }
      object = board;
    } else {
      std::vector<std::vector<cv::Point2f>> marker_corners;
      std::vector<int> marker_ids, ids;
      cv::aruco::detectMarkers(gray, charuco->dictionary, marker_corners, marker_ids);
      if (marker_ids.size() < 4) {
        v.reason = "only " + std::to_string(marker_ids.size()) + " ArUco markers found";
        r.views.push_back(v);
        continue;
      }
      cv::aruco::interpolateCornersCharuco(marker_corners, marker_ids, gray, charuco, corners, ids);
      if (corners.size() < 8) {
        v.reason = "only " + std::to_string(corners.size()) + " ChArUco corners";
        r.views.push_back(v);
        continue;
      }
      for (int id : ids) object.push_back(charuco->chessboardCorners[static_cast<size_t>(id)]);
    }
    v.used = true;
    v.corners = static_cast<int>(corners.size());
    r.views.push_back(v);
    r.image_points.push_back(corners);
    r.object_points.push_back(object);
    r.used_files.push_back(v.file);
  }
  const int used = static_cast<int>(r.image_points.size());
  if (used < o.min_views) {
    std::string rejected;
    for (const auto& v : r.views)
      if (!v.used) rejected += "\n  " + v.file + ": " + v.reason;
    throw SessionError("intrinsics: " + o.images_dir + ": " + std::to_string(used) +
                       " usable views of " + std::to_string(files.size()) + ", at least " +
                       std::to_string(o.min_views) + " needed" + rejected);
  }

  std::vector<cv::Mat> rvecs, tvecs;
  cv::Mat std_extrinsics, per_view;
  r.camera_matrix = cv::Mat::eye(3, 3, CV_64F);
  r.dist_coeffs = cv::Mat::zeros(1, 5, CV_64F);
  try {
    r.rms_px = cv::calibrateCamera(r.object_points, r.image_points, cv::Size(r.width, r.height),
                                   r.camera_matrix, r.dist_coeffs, rvecs, tvecs, r.std_intrinsics,
                                   std_extrinsics, per_view, o.calibration_flags);
  } catch (const cv::Exception& e) {
    throw SessionError(std::string("intrinsics: cv::calibrateCamera failed: ") + e.what());
  }
  r.dist_coeffs = r.dist_coeffs.reshape(1, 1);
  for (size_t i = 0, k = 0; i < r.views.size(); ++i) {
    if (r.views[i].used) r.views[i].rms_px = per_view.at<double>(static_cast<int>(k++));
  }

  // Coverage: cells of a 16x10 grid over the image that hold at least one corner.
  std::vector<char> cells(kCoverageCols * kCoverageRows, 0);
  for (const auto& view : r.image_points) {
    for (const auto& p : view) {
      const int cx =
          std::clamp(static_cast<int>(p.x / r.width * kCoverageCols), 0, kCoverageCols - 1);
      const int cy =
          std::clamp(static_cast<int>(p.y / r.height * kCoverageRows), 0, kCoverageRows - 1);
      cells[static_cast<size_t>(cy * kCoverageCols + cx)] = 1;
    }
  }
  r.coverage_fraction =
      static_cast<double>(std::count(cells.begin(), cells.end(), 1)) / cells.size();

  // ---- report
  static const char* kNames[] = {"fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2",    "k3",
                                 "k4", "k5", "k6", "s1", "s2", "s3", "s4", "tau_x", "tau_y"};
  nlohmann::json sigma = nlohmann::json::object();
  for (int i = 0; i < std::min<int>(static_cast<int>(r.std_intrinsics.total()), 18); ++i) {
    const double s = r.std_intrinsics.at<double>(i);
    if (i >= 4 && i - 4 >= static_cast<int>(r.dist_coeffs.total())) break;
    sigma[kNames[i]] = s;
  }
  nlohmann::json views_json = nlohmann::json::array(), rejected = nlohmann::json::array();
  for (const auto& v : r.views) {
    if (v.used) {
      views_json.push_back({{"file", v.file}, {"rms_px", v.rms_px}, {"corners", v.corners}});
    } else {
      rejected.push_back({{"file", v.file}, {"reason", v.reason}});
    }
  }
  nlohmann::json dist = nlohmann::json::array();
  for (size_t i = 0; i < r.dist_coeffs.total(); ++i)
    dist.push_back(r.dist_coeffs.at<double>(static_cast<int>(i)));
  const core::Pinhole ph = r.pinhole();
  r.report = {
      {"session", "intrinsics"},
      {"created_utc", utc_now_iso8601()},
      {"images", o.images_dir},
      {"board",
       {{"kind", o.board == BoardKind::kChessboard ? "chessboard" : "charuco"},
        {"cols", o.board_cols},
        {"rows", o.board_rows},
        {"square", o.square_size}}},
      {"image_width", r.width},
      {"image_height", r.height},
      {"views_used", used},
      {"views_rejected", rejected},
      {"views", views_json},
      {"rms_px", r.rms_px},
      {"fx", ph.fx},
      {"fy", ph.fy},
      {"cx", ph.cx},
      {"cy", ph.cy},
      {"distortion", dist},
      {"distortion_order", "k1 k2 p1 p2 k3 (OpenCV)"},
      {"sigma", sigma},
      {"coverage_fraction", r.coverage_fraction},
      {"coverage_grid", std::to_string(kCoverageCols) + "x" + std::to_string(kCoverageRows)},
      {"outputs", {"intrinsics.yaml", "report.json", "coverage.png", "per_view_error.png"}}};

  ensure_directory(o.out_dir);
  write_intrinsics_yaml(o.out_dir + "/intrinsics.yaml", r.camera_matrix, r.dist_coeffs, r.width,
                        r.height, r.std_intrinsics);
  {
    Plot p;
    p.title = "Chessboard corners over the image (" + std::to_string(used) + " views)";
    char note[160];
    std::snprintf(note, sizeof note, "coverage %.0f %% of %dx%d cells; rms %.3f px",
                  100 * r.coverage_fraction, kCoverageCols, kCoverageRows, r.rms_px);
    p.note = note;
    p.x_label = "u (px)";
    p.y_label = "v (px)";
    p.fixed_range = true;
    p.x_min = -0.5, p.x_max = r.width - 0.5, p.y_min = -0.5, p.y_max = r.height - 0.5;
    p.y_down = true;
    for (size_t k = 0; k < r.image_points.size(); ++k) {
      PlotSeries s;
      s.colour = static_cast<int>(k);
      for (const auto& q : r.image_points[k]) {
        s.x.push_back(q.x);
        s.y.push_back(q.y);
      }
      p.series.push_back(std::move(s));
    }
    p.save_png(o.out_dir + "/coverage.png");
  }
  {
    Plot p;
    p.title = "Reprojection RMS per view";
    p.x_label = "view (index among used views; names in report.json)";
    p.y_label = "RMS (px)";
    PlotSeries s;
    s.bars = true;
    s.label = "per-view RMS";
    int k = 0;
    for (const auto& v : r.views) {
      if (!v.used) continue;
      s.x.push_back(k++);
      s.y.push_back(v.rms_px);
    }
    p.series.push_back(s);
    PlotSeries all;
    all.label = "overall RMS";
    all.line = true;
    all.colour = 1;
    all.x = {-0.5, k - 0.5};
    all.y = {r.rms_px, r.rms_px};
    p.series.push_back(all);
    p.save_png(o.out_dir + "/per_view_error.png");
  }
  write_json_atomic(o.out_dir + "/report.json", r.report);
  return r;
}

}  // namespace ptz::calibration
