// The intrinsics session on real images (OpenCV's 13 chessboard views, 9x6, square 1), side by side
// with a plain cv::calibrateCamera on the same views; on ChArUco views rendered through a known
// lens; and its bad-input paths.
#include "calibration/intrinsics_session.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "calibration/session_common.hpp"
#include "tests/calibration/temp_dir.hpp"

namespace ptz::calibration {
namespace {

namespace fs = std::filesystem;

std::string chessboard_dir() { return std::string(PTZ_SHARED_DATA_DIR) + "/opencv-chessboard"; }

std::string temp_dir(const std::string& name) { return fresh_temp_dir("ptz_calib_test_", name); }

TEST(IntrinsicsSession, MatchesPlainOpenCvOnTheRealChessboardViews) {
  if (!fs::is_directory(chessboard_dir())) GTEST_SKIP() << chessboard_dir() << " absent";
  IntrinsicsOptions o;
  o.images_dir = chessboard_dir();
  o.board_cols = 9;
  o.board_rows = 6;
  o.square_size = 1.0;
  o.out_dir = temp_dir("intrinsics");
  const IntrinsicsResult r = run_intrinsics_session(o);
  ASSERT_GE(r.used_files.size(), 10u);

  // Plain OpenCV on the same views: default detection flags, the usual 11x11 cornerSubPix.
  std::vector<std::vector<cv::Point2f>> image_points;
  std::vector<std::vector<cv::Point3f>> object_points;
  std::vector<cv::Point3f> board;
  for (int y = 0; y < 6; ++y)
    for (int x = 0; x < 9; ++x)
      board.emplace_back(static_cast<float>(x), static_cast<float>(y), 0.f);
  cv::Size size;
  for (const auto& f : r.used_files) {
    const cv::Mat g = cv::imread(chessboard_dir() + "/" + f, cv::IMREAD_GRAYSCALE);
    size = g.size();
    std::vector<cv::Point2f> c;
    ASSERT_TRUE(cv::findChessboardCorners(g, cv::Size(9, 6), c)) << f;
    cv::cornerSubPix(g, c, cv::Size(11, 11), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 0.01));
    image_points.push_back(c);
    object_points.push_back(board);
  }
  cv::Mat k, d;
  std::vector<cv::Mat> rv, tv;
  const double rms = cv::calibrateCamera(object_points, image_points, size, k, d, rv, tv);

  const auto& j = r.report;
  std::printf("ours:   fx %.3f fy %.3f cx %.3f cy %.3f rms %.4f (views %d)\n",
              j["fx"].get<double>(), j["fy"].get<double>(), j["cx"].get<double>(),
              j["cy"].get<double>(), j["rms_px"].get<double>(), j["views_used"].get<int>());
  std::printf("opencv: fx %.3f fy %.3f cx %.3f cy %.3f rms %.4f\n", k.at<double>(0, 0),
              k.at<double>(1, 1), k.at<double>(0, 2), k.at<double>(1, 2), rms);
  std::printf("sigma:  fx %.3f fy %.3f cx %.3f cy %.3f k1 %.5f\n", j["sigma"]["fx"].get<double>(),
              j["sigma"]["fy"].get<double>(), j["sigma"]["cx"].get<double>(),
              j["sigma"]["cy"].get<double>(), j["sigma"]["k1"].get<double>());
  EXPECT_NEAR(j["fx"].get<double>() / k.at<double>(0, 0), 1.0, 0.005);
  EXPECT_NEAR(j["fy"].get<double>() / k.at<double>(1, 1), 1.0, 0.005);
  EXPECT_NEAR(j["cx"].get<double>(), k.at<double>(0, 2), 2.0);
  EXPECT_NEAR(j["cy"].get<double>(), k.at<double>(1, 2), 2.0);
  EXPECT_NEAR(j["rms_px"].get<double>(), rms, 0.05);
  for (const char* p : {"fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"}) {
    ASSERT_TRUE(j["sigma"].contains(p)) << p;
    EXPECT_GT(j["sigma"][p].get<double>(), 0.0) << p;
  }
  EXPECT_TRUE(j["views_rejected"].is_array());
  EXPECT_EQ(j["views_used"].get<int>() + static_cast<int>(j["views_rejected"].size()), 13);
  EXPECT_GT(j["coverage_fraction"].get<double>(), 0.3);
  ASSERT_EQ(j["views"].size(), r.used_files.size());

  // The YAML other tools read.
  const IntrinsicsFile f = read_intrinsics_yaml(o.out_dir + "/intrinsics.yaml");
  EXPECT_EQ(f.width, 640);
  EXPECT_EQ(f.height, 480);
  EXPECT_DOUBLE_EQ(f.pinhole.fx, j["fx"].get<double>());
  // The sigmas go into the YAML too: `fit --master-intrinsics` takes them as its prior's.
  ASSERT_TRUE(f.sigma.has_value());
  EXPECT_DOUBLE_EQ((*f.sigma)[2], j["sigma"]["cx"].get<double>());
  EXPECT_DOUBLE_EQ((*f.sigma)[3], j["sigma"]["cy"].get<double>());
  for (const char* out : {"report.json", "coverage.png", "per_view_error.png"}) {
    EXPECT_TRUE(fs::is_regular_file(o.out_dir + "/" + out)) << out;
  }
}

TEST(IntrinsicsSession, TooFewViewsFailsNamingTheFolder) {
  if (!fs::is_directory(chessboard_dir())) GTEST_SKIP() << chessboard_dir() << " absent";
  const std::string in = temp_dir("two_views");
  fs::copy_file(chessboard_dir() + "/left01.jpg", in + "/left01.jpg");
  fs::copy_file(chessboard_dir() + "/left02.jpg", in + "/left02.jpg");
  IntrinsicsOptions o;
  o.images_dir = in;
  o.out_dir = temp_dir("two_views_out");
  try {
    run_intrinsics_session(o);
    FAIL() << "expected SessionError";
  } catch (const SessionError& e) {
    EXPECT_NE(std::string(e.what()).find(in), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("2 usable views"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(o.out_dir + "/intrinsics.yaml"));
}

TEST(IntrinsicsSession, NoBoardFoundListsEveryViewWithItsReason) {
  const std::string in = temp_dir("no_board");
  for (int i = 0; i < 4; ++i) {
    cv::Mat noise(480, 640, CV_8U);
    cv::randu(noise, 0, 255);
    cv::imwrite(in + "/v" + std::to_string(i) + ".png", noise);
  }
  IntrinsicsOptions o;
  o.images_dir = in;
  o.out_dir = temp_dir("no_board_out");
  try {
    run_intrinsics_session(o);
    FAIL() << "expected SessionError";
  } catch (const SessionError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("0 usable views of 4"), std::string::npos) << m;
    EXPECT_NE(m.find("v3.png: no 9x6 chessboard found"), std::string::npos) << m;
  }
}

// A ChArUco board (8x6 squares of 30 mm, DICT_5X5_100) rendered into 800x600 views through a known
// lens with barrel distortion, from 12 poses; each output pixel is undistorted, its ray meets the
// board plane and the board's drawn image is sampled there. Blur and noise as a real sensor.
TEST(IntrinsicsSession, RecoversAKnownLensFromChArUcoViews) {
  const int squares_x = 8, squares_y = 6, px_per_square = 120;
  const double square_m = 0.03;
  const auto board = cv::aruco::CharucoBoard::create(
      squares_x, squares_y, static_cast<float>(square_m), static_cast<float>(0.7 * square_m),
      cv::aruco::getPredefinedDictionary(cv::aruco::DICT_5X5_100));
  cv::Mat drawn;
  board->draw(cv::Size(squares_x * px_per_square, squares_y * px_per_square), drawn, 0, 1);
  cv::GaussianBlur(drawn, drawn, cv::Size(0, 0), 1.2);  // the views sample it at ~2.5:1
  const cv::Size size(800, 600);
  const cv::Matx33d k(700, 0, 408, 0, 702, 293, 0, 0, 1);
  const cv::Vec<double, 5> dist(-0.12, 0.05, 0.0004, -0.0003, 0.0);
  // Undistorted normalised coordinates of every output pixel (the lens is invertible here).
  std::vector<cv::Point2f> grid, normalised;
  for (int v = 0; v < size.height; ++v)
    for (int u = 0; u < size.width; ++u) grid.emplace_back(u, v);
  cv::undistortPoints(grid, normalised, k, dist, cv::noArray(), cv::noArray(),
                      cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 40, 1e-9));
  const std::string dir = temp_dir("charuco_views");
  cv::RNG rng(11);
  const double half_w = 0.5 * squares_x * square_m, half_h = 0.5 * squares_y * square_m;
  for (int view = 0; view < 12; ++view) {
    // Board centre 0.40-0.55 m ahead, turned up to ~35 deg, shifted over the image.
    const cv::Vec3d rvec(0.6 * std::sin(view * 1.3), 0.6 * std::cos(view * 0.9),
                         0.3 * std::sin(view));
    const cv::Vec3d centre(0.08 * std::sin(view * 2.1), 0.06 * std::cos(view * 1.7),
                           0.40 + 0.015 * view);
    cv::Matx33d rot;
    cv::Rodrigues(rvec, rot);
    // Board point (x, y) in metres from its top-left corner: centre + R * (x - w/2, y - h/2, 0).
    const cv::Vec3d ex(rot(0, 0), rot(1, 0), rot(2, 0)), ey(rot(0, 1), rot(1, 1), rot(2, 1));
    const cv::Vec3d normal = ex.cross(ey);
    const cv::Vec3d origin = centre - half_w * ex - half_h * ey;
    cv::Mat map_x(size, CV_32F), map_y(size, CV_32F);
    for (int v = 0; v < size.height; ++v) {
      for (int u = 0; u < size.width; ++u) {
        const cv::Point2f n = normalised[static_cast<size_t>(v) * size.width + u];
        const cv::Vec3d ray(n.x, n.y, 1.0);
        const double t = origin.dot(normal) / ray.dot(normal);
        const cv::Vec3d hit = t * ray - origin;
        map_x.at<float>(v, u) = static_cast<float>(hit.dot(ex) / square_m * px_per_square);
        map_y.at<float>(v, u) = static_cast<float>(hit.dot(ey) / square_m * px_per_square);
      }
    }
    cv::Mat image, noise(size, CV_16S);
    cv::remap(drawn, image, map_x, map_y, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(200));
    cv::GaussianBlur(image, image, cv::Size(0, 0), 0.8);
    rng.fill(noise, cv::RNG::NORMAL, 0, 2.0);
    cv::Mat image16;
    image.convertTo(image16, CV_16S);
    image16 += noise;
    image16.convertTo(image, CV_8U);
    char name[32];
    std::snprintf(name, sizeof name, "/view_%02d.png", view);
    cv::imwrite(dir + name, image);
  }
  IntrinsicsOptions o;
  o.images_dir = dir;
  o.board = BoardKind::kCharuco;
  o.board_cols = squares_x;
  o.board_rows = squares_y;
  o.square_size = square_m;
  o.out_dir = temp_dir("charuco_out");
  const IntrinsicsResult r = run_intrinsics_session(o);
  const cv::Matx33d m = r.camera_matrix;
  std::printf("ChArUco: %zu views, rms %.3f px, fx %.2f fy %.2f cx %.2f cy %.2f k1 %.4f k2 %.4f\n",
              r.used_files.size(), r.rms_px, m(0, 0), m(1, 1), m(0, 2), m(1, 2),
              r.dist_coeffs.at<double>(0), r.dist_coeffs.at<double>(1));
  EXPECT_GE(r.used_files.size(), 10u);
  EXPECT_LT(r.rms_px, 0.3);
  EXPECT_NEAR(m(0, 0), 700, 700 * 0.005);
  EXPECT_NEAR(m(1, 1), 702, 702 * 0.005);
  EXPECT_NEAR(m(0, 2), 408, 2.0);
  EXPECT_NEAR(m(1, 2), 293, 2.0);
  EXPECT_NEAR(r.dist_coeffs.at<double>(0), -0.12, 0.02);
  EXPECT_EQ(r.report.at("board").at("kind"), "charuco") << r.report.dump(1);
  EXPECT_TRUE(fs::exists(o.out_dir + "/intrinsics.yaml"));
}

TEST(IntrinsicsSession, MissingFolderAndEmptyFolderAreReported) {
  IntrinsicsOptions o;
  o.images_dir = "/nonexistent/views";
  o.out_dir = temp_dir("missing_out");
  EXPECT_THROW(run_intrinsics_session(o), SessionError);
  o.images_dir = temp_dir("empty");
  try {
    run_intrinsics_session(o);
    FAIL();
  } catch (const SessionError& e) {
    EXPECT_NE(std::string(e.what()).find("no image files"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace ptz::calibration
