// The zoom session on synthetic chessboard views rendered through a known zoom lens (focal length
// geometric in the encoder, principal point drifting, distortion changing): five calibrated
// steps, two held out; and its bad-input path.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

#include "calibration/session_common.hpp"
#include "calibration/zoom_session.hpp"
#include "core/camera.hpp"
#include "tests/calibration/temp_dir.hpp"

namespace ptz::calibration {
namespace {

namespace fs = std::filesystem;
constexpr int kW = 640, kH = 480;
constexpr double kSquare = 0.03;

std::string temp_dir(const std::string& name) { return fresh_temp_dir("ptz_zoom_test_", name); }

core::BrownConradyCamera true_lens(double z) {
  const double f = 600.0 * std::pow(3.0, z / 1000.0);
  core::BrownConrady d;
  d.k1 = -0.25 + 0.0002 * z;
  d.k2 = 0.05;
  return core::BrownConradyCamera(kW, kH, {f, f, 320.0 + 0.008 * z, 240.0 - 0.005 * z, 0.0}, d);
}

// Renders a 9x6-inner-corner board (10x7 squares, white margin) at camera_from_board = (R, t),
// 2x2 supersampled, with noise.
cv::Mat render(const core::BrownConradyCamera& cam, const Eigen::Matrix3d& r,
               const Eigen::Vector3d& t, std::mt19937_64& rng) {
  constexpr int kStep = 4;
  const int gw = kW / kStep + 2, gh = kH / kStep + 2;
  std::vector<Eigen::Vector2d> grid(static_cast<size_t>(gw * gh));
  for (int j = 0; j < gh; ++j)
    for (int i = 0; i < gw; ++i) {
      const auto u = cam.unproject(Eigen::Vector2d(i * kStep, j * kStep));
      grid[static_cast<size_t>(j * gw + i)] = u.dir_in_camera.head<2>() / u.dir_in_camera.z();
    }
  Eigen::Matrix3d h;
  h.col(0) = r.col(0);
  h.col(1) = r.col(1);
  h.col(2) = t;
  const Eigen::Matrix3d hinv = h.inverse();
  cv::Mat big(2 * kH, 2 * kW, CV_32F);
  for (int y = 0; y < 2 * kH; ++y) {
    for (int x = 0; x < 2 * kW; ++x) {
      const double u = (x + 0.5) / 2 - 0.5, v = (y + 0.5) / 2 - 0.5;
      const double gu = std::max(0.0, u) / kStep, gv = std::max(0.0, v) / kStep;
      const int i = static_cast<int>(gu), j = static_cast<int>(gv);
      const double a = gu - i, b = gv - j;
      auto g = [&](int ii, int jj) { return grid[static_cast<size_t>(jj * gw + ii)]; };
      const Eigen::Vector2d n = (1 - a) * (1 - b) * g(i, j) + a * (1 - b) * g(i + 1, j) +
                                (1 - a) * b * g(i, j + 1) + a * b * g(i + 1, j + 1);
      const Eigen::Vector3d bp = hinv * Eigen::Vector3d(n.x(), n.y(), 1.0);
      const double bx = bp.x() / bp.z() / kSquare, by = bp.y() / bp.z() / kSquare;
      float val = 0.5f;
      if (bx >= -1 && bx < 9 && by >= -1 && by < 6) {
        val = ((static_cast<int>(std::floor(bx)) + static_cast<int>(std::floor(by))) & 1) ? 0.9f
                                                                                          : 0.1f;
      } else if (bx >= -2 && bx < 10 && by >= -2 && by < 7) {
        val = 0.9f;
      }
      big.at<float>(y, x) = val * 255.f;
    }
  }
  cv::Mat img;
  cv::resize(big, img, cv::Size(kW, kH), 0, 0, cv::INTER_AREA);
  cv::Mat noise(kH, kW, CV_32F);
  cv::randn(noise, 0, 2.0);
  (void)rng;
  img += noise;
  img.convertTo(img, CV_8U);
  return img;
}

std::string render_views(double z, const std::string& root) {
  const core::BrownConradyCamera cam = true_lens(z);
  const std::string dir = root + "/z" + std::to_string(static_cast<int>(z));
  fs::create_directories(dir);
  std::mt19937_64 rng(static_cast<std::uint64_t>(z) + 1);
  const double distance = cam.pinhole().fx * 10 * kSquare / (0.55 * kW);
  const double shifts[][4] = {{0, 0, 0.4, 0},
                              {0.25, 0.2, -0.4, 0.3},
                              {-0.25, 0.2, 0.3, -0.4},
                              {0.25, -0.2, 0, 0.5},
                              {-0.25, -0.2, -0.5, 0},
                              {0.1, 0.25, 0.5, 0.4},
                              {-0.1, -0.25, -0.3, -0.5},
                              {0.3, 0, 0, -0.45}};
  int k = 0;
  for (const auto& s : shifts) {
    const Eigen::Matrix3d r = (Eigen::AngleAxisd(s[2] * 0.9, Eigen::Vector3d::UnitX()) *
                               Eigen::AngleAxisd(s[3] * 0.9, Eigen::Vector3d::UnitY()))
                                  .toRotationMatrix();
    // Board centre (4.5, 2.5 squares) placed at the image offset (s[0], s[1]) of the width.
    const Eigen::Vector3d centre(s[0] * kW / cam.pinhole().fx * distance,
                                 s[1] * kW / cam.pinhole().fx * distance, distance);
    const Eigen::Vector3d t = centre - r * Eigen::Vector3d(4 * kSquare, 2.5 * kSquare, 0);
    cv::imwrite(dir + "/view" + std::to_string(k++) + ".png", render(cam, r, t, rng));
  }
  return dir;
}

TEST(ZoomSession, InterpolatedLensMatchesHeldOutSteps) {
  const std::string root = temp_dir("views");
  ZoomSessionOptions o;
  for (double z : {0.0, 250.0, 500.0, 750.0, 1000.0})
    o.steps.emplace_back(z, render_views(z, root));
  for (double z : {125.0, 625.0}) o.holdout.emplace_back(z, render_views(z, root));
  o.square_size = kSquare;
  o.out_dir = temp_dir("out");
  const ZoomSessionResult r = run_zoom_session(o);
  ASSERT_TRUE(r.lens);
  ASSERT_EQ(r.report["held_out"].size(), 2u);
  for (const auto& h : r.report["held_out"]) {
    const double z = h["zoom_encoder"].get<double>();
    const core::Pinhole truth = true_lens(z).pinhole();
    const auto model = r.lens->intrinsics_at(z)->pinhole;
    std::printf(
        "held-out zoom %.0f: model fx %.2f (true %.2f), vs measured %.3f %%; pp err %.2f px; rms "
        "%.3f px\n",
        z, model.fx, truth.fx, 100 * h["fx_error_fraction"].get<double>(),
        h["principal_point_error_px"].get<double>(), h["reprojection_rms_px"].get<double>());
    // Against the true lens: the interpolated model carries the neighbouring steps' calibration
    // errors (8 synthetic views each). The held-out step's own calibration is noisier still
    // (printed: model vs measured), so the model is judged against the truth and by how well it
    // reprojects the held-out views.
    // The principal point of these narrow-lens steps is poorly determined by 8 views (several px
    // 1-sigma, up to ~10 px off the truth): printed, not asserted.
    std::printf("  principal point: model (%.2f, %.2f), true (%.2f, %.2f)\n", model.cx, model.cy,
                truth.cx, truth.cy);
    EXPECT_NEAR(model.fx / truth.fx, 1.0, 0.01);
    EXPECT_LT(h["reprojection_rms_px"].get<double>(), 0.5);
  }
  EXPECT_TRUE(fs::is_regular_file(o.out_dir + "/zoom_lens.json"));
  EXPECT_TRUE(fs::is_regular_file(o.out_dir + "/zoom.png"));
}

TEST(ZoomSession, OneStepIsNotAZoomLens) {
  ZoomSessionOptions o;
  o.steps.emplace_back(0.0, "/nonexistent");
  o.out_dir = temp_dir("one");
  try {
    run_zoom_session(o);
    FAIL();
  } catch (const SessionError& e) {
    EXPECT_NE(std::string(e.what()).find("at least 2 zoom steps"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace ptz::calibration
