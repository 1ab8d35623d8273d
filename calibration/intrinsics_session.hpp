// `ptztrack-calib intrinsics`: chessboard (or ChArUco) intrinsic calibration of one camera from a
// folder of views, with a report a person can judge: RMS, per-view error, 1-sigma of every
// parameter, which views failed and why, and how much of the image the corners covered.
// Output: intrinsics.yaml (OpenCV FileStorage: camera_matrix, distortion_coefficients,
// image_width, image_height), report.json, coverage.png, per_view_error.png. docs/calibration.md.
#pragma once

#include <array>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/camera.hpp"

namespace ptz::calibration {

enum class BoardKind { kChessboard, kCharuco };

struct IntrinsicsOptions {
  std::string images_dir;  // every *.png, *.jpg, *.jpeg, *.bmp, *.tif in it (sorted)
  BoardKind board = BoardKind::kChessboard;
  int board_cols = 9, board_rows = 6;  // inner corners (chessboard); squares (ChArUco)
  double square_size = 1.0;            // any unit; the extrinsics come out in it
  double charuco_marker_size = 0.0;    // ChArUco: marker side, same unit (default 0.7 * square)
  std::string charuco_dictionary = "DICT_5X5_100";
  int min_views = 3;               // fewer usable views: SessionError
  int calibration_flags = 0;       // cv::calibrateCamera flags (0: 5 coefficients k1 k2 p1 p2 k3)
  cv::Size subpix_window{11, 11};  // cornerSubPix half window
  std::string out_dir;
  void check() const;  // throws SessionError naming the option
};

struct ViewResult {
  std::string file;
  bool used = false;
  std::string reason;   // why rejected
  double rms_px = 0.0;  // reprojection RMS of this view
  int corners = 0;
};

struct IntrinsicsResult {
  int width = 0, height = 0;
  cv::Mat camera_matrix, dist_coeffs;  // CV_64F, 3x3 and 1xN (k1 k2 p1 p2 k3 ...)
  double rms_px = 0.0;                 // cv::calibrateCamera's RMS over all corners
  std::vector<ViewResult> views;
  cv::Mat std_intrinsics;          // stdDeviationsIntrinsics (fx fy cx cy k1 k2 p1 p2 k3 ...)
  double coverage_fraction = 0.0;  // of a 16x10 cell grid over the image, cells holding a corner
  std::vector<std::vector<cv::Point2f>> image_points;  // of the used views
  std::vector<std::vector<cv::Point3f>> object_points;
  std::vector<std::string> used_files;
  nlohmann::json report;  // report.json as written

  core::Pinhole pinhole() const;
  core::BrownConrady distortion() const;
};

// Detects, calibrates and writes the outputs into options.out_dir. Throws SessionError for bad
// input (folder missing, no images, images of different sizes, too few views with a board).
IntrinsicsResult run_intrinsics_session(const IntrinsicsOptions& options);

// Detection alone (exposed for the test's side-by-side run): sub-pixel chessboard corners, or
// false with the reason.
bool detect_chessboard(const cv::Mat& gray, cv::Size pattern, cv::Size subpix_window,
                       std::vector<cv::Point2f>* corners, std::string* reason);

// OpenCV FileStorage YAML (camera_matrix, distortion_coefficients, image_width, image_height),
// and when given std_deviations_intrinsics: the 1-sigma of fx fy cx cy k1 k2 p1 p2 k3 (OpenCV's
// stdDeviationsIntrinsics order), which `fit --master-intrinsics` takes as its prior's sigmas.
void write_intrinsics_yaml(const std::string& path, const cv::Mat& camera_matrix,
                           const cv::Mat& dist_coeffs, int width, int height,
                           const cv::Mat& std_deviations = cv::Mat());
// Reads the same; throws SessionError naming the path and the missing or malformed key.
struct IntrinsicsFile {
  int width = 0, height = 0;
  core::Pinhole pinhole;
  core::BrownConrady distortion;
  // std_deviations_intrinsics, when the file has it: fx fy cx cy k1 k2 p1 p2 k3.
  std::optional<std::array<double, 9>> sigma;
};
IntrinsicsFile read_intrinsics_yaml(const std::string& path);

}  // namespace ptz::calibration
