// Cross-view match (tracking/slave_locator.hpp): a scene rendered once at the master's resolution
// and once at 5x (the slave), the slave's located point must be found in the master image to a
// small fraction of a master pixel.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <opencv2/imgproc.hpp>

#include "core/camera.hpp"
#include "tracking/slave_locator.hpp"

namespace ptz::tracking {
namespace {

constexpr double kRatio = 5.0;
constexpr double kMasterFocal = 1000.0;

// Grey level at master coordinates (x, y): textured backdrop, a striped dark ellipse at `c`.
double scene(double x, double y, const Eigen::Vector2d& c) {
  const double dx = (x - c.x()) / 7.0, dy = (y - c.y()) / 3.5;
  if (dx * dx + dy * dy <= 1.0) return 45.0 + 20.0 * std::sin(1.7 * (x - c.x()));
  return 120.0 + 25.0 * std::sin(0.61 * x) * std::cos(0.43 * y) + 10.0 * std::sin(0.17 * x + 0.9 * y);
}

// Pixel (i, j) covers [i - 0.5, i + 0.5] x [j - 0.5, j + 0.5] of its own grid; `to_master` maps
// the grid to master coordinates (scale, offset). n x n samples per pixel.
cv::Mat render(cv::Size size, double scale, const Eigen::Vector2d& offset, const Eigen::Vector2d& c,
               int n) {
  cv::Mat img(size, CV_8UC1);
  for (int j = 0; j < size.height; ++j) {
    for (int i = 0; i < size.width; ++i) {
      double sum = 0.0;
      for (int a = 0; a < n; ++a) {
        for (int b = 0; b < n; ++b) {
          const double u = i - 0.5 + (a + 0.5) / n, v = j - 0.5 + (b + 0.5) / n;
          sum += scene(offset.x() + u * scale, offset.y() + v * scale, c);
        }
      }
      img.at<std::uint8_t>(j, i) = cv::saturate_cast<std::uint8_t>(sum / (n * n));
    }
  }
  return img;
}

TEST(CrossView, FindsTheSlavesLocatedPointInTheMasterToSubPixel) {
  const Eigen::Vector2d target(40.37, 30.71);  // ellipse centre, master pixels
  const cv::Mat master = render({80, 60}, 1.0, {0.0, 0.0}, target, 6);
  // Slave: 5x the master's resolution, its pixel (159.5, 119.5) at the target centre.
  const cv::Size slave_size(320, 240);
  const Eigen::Vector2d slave_centre(159.5, 119.5);
  const Eigen::Vector2d slave_offset = target - slave_centre / kRatio;
  const cv::Mat slave = render(slave_size, 1.0 / kRatio, slave_offset, target, 2);
  const core::BrownConradyCamera slave_camera(
      slave_size.width, slave_size.height,
      core::Pinhole{kRatio * kMasterFocal, kRatio * kMasterFocal, 159.5, 119.5, 0.0}, {});

  SlaveLocation loc;
  loc.status = LocateStatus::kOk;
  loc.pixel = slave_centre;
  loc.silhouette_rect = cv::Rect(100, 90, 120, 60);
  loc.silhouette = cv::Mat::zeros(loc.silhouette_rect.size(), CV_8UC1);
  for (int y = 0; y < loc.silhouette.rows; ++y) {
    for (int x = 0; x < loc.silhouette.cols; ++x) {
      const Eigen::Vector2d m =
          slave_offset + Eigen::Vector2d(loc.silhouette_rect.x + x, loc.silhouette_rect.y + y) / kRatio;
      const double dx = (m.x() - target.x()) / 7.0, dy = (m.y() - target.y()) / 3.5;
      if (dx * dx + dy * dy <= 1.0) loc.silhouette.at<std::uint8_t>(y, x) = 255;
    }
  }
  const CrossViewOptions options;
  const SlaveView view = make_slave_view(slave, slave_camera, loc, kMasterFocal, options);
  ASSERT_TRUE(view.ok());
  // The track's prediction is a few pixels off.
  const CrossViewMatch match = match_slave_view(view, master, target + Eigen::Vector2d(2.6, -1.8), options);
  ASSERT_TRUE(match.ok) << "score " << match.score;
  EXPECT_GT(match.score, 0.9);
  EXPECT_LT((match.master_px - target).norm(), 0.1)
      << match.master_px.transpose() << " vs " << target.transpose();
  std::printf("cross-view match error %.3f master px, score %.3f\n", (match.master_px - target).norm(),
              match.score);

  // Outside the search radius: no match rather than a wrong one.
  const CrossViewMatch far = match_slave_view(view, master, target + Eigen::Vector2d(12.0, 0.0), options);
  if (far.ok) {
    EXPECT_LT((far.master_px - target).norm(), 0.5);
  }
  // No silhouette: no view.
  SlaveLocation bare = loc;
  bare.silhouette.release();
  EXPECT_FALSE(make_slave_view(slave, slave_camera, bare, kMasterFocal, options).ok());
}

}  // namespace
}  // namespace ptz::tracking
