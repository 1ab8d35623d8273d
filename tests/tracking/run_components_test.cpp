#include "tracking/run_components.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <opencv2/imgproc.hpp>
#include <vector>

namespace ptz::tracking {
namespace {

// The run-based components must equal OpenCV's 8-connected labelling: same set of components
// with the same area, box and centroid, in the raster order of their first pixel.
void expect_same_as_opencv(const cv::Mat& mask) {
  RunComponents rc;
  rc.compute(mask);
  cv::Mat labels, stats, centroids;
  const int n = cv::connectedComponentsWithStats(mask, labels, stats, centroids, 8, CV_32S);
  ASSERT_EQ(static_cast<int>(rc.components().size()), n - 1);
  // OpenCV's label order need not be raster order: order its components by their first pixel.
  std::vector<int> first(n, -1);
  for (int y = 0; y < labels.rows; ++y) {
    for (int x = 0; x < labels.cols; ++x) {
      const int l = labels.at<int>(y, x);
      if (l > 0 && first[l] < 0) first[l] = y * labels.cols + x;
    }
  }
  std::vector<int> order;
  for (int l = 1; l < n; ++l) order.push_back(l);
  std::sort(order.begin(), order.end(), [&](int a, int b) { return first[a] < first[b]; });
  for (int i = 0; i < n - 1; ++i) {
    const ComponentStats& c = rc.components()[static_cast<size_t>(i)];
    const int l = order[static_cast<size_t>(i)];
    EXPECT_EQ(c.area, stats.at<int>(l, cv::CC_STAT_AREA)) << "component " << i;
    EXPECT_EQ(c.left, stats.at<int>(l, cv::CC_STAT_LEFT));
    EXPECT_EQ(c.top, stats.at<int>(l, cv::CC_STAT_TOP));
    EXPECT_EQ(c.width(), stats.at<int>(l, cv::CC_STAT_WIDTH));
    EXPECT_EQ(c.height(), stats.at<int>(l, cv::CC_STAT_HEIGHT));
    EXPECT_NEAR(c.centroid_x, centroids.at<double>(l, 0), 1e-9);
    EXPECT_NEAR(c.centroid_y, centroids.at<double>(l, 1), 1e-9);
  }
  // Painting every component gives the mask back; painting one gives exactly its pixels.
  std::vector<std::uint8_t> all(rc.components().size(), 1);
  cv::Mat painted = cv::Mat::zeros(mask.size(), CV_8UC1);
  rc.paint(all, 255, &painted);
  cv::Mat nonzero = mask != 0;
  EXPECT_EQ(cv::countNonZero(painted != nonzero), 0);
  if (n > 1) {
    std::vector<std::uint8_t> one(rc.components().size(), 0);
    one[0] = 1;
    cv::Mat single = cv::Mat::zeros(mask.size(), CV_8UC1);
    rc.paint(one, 255, &single);
    EXPECT_EQ(cv::countNonZero(single != (labels == order[0])), 0);
  }
}

TEST(RunComponents, RandomSparseMasksMatchOpenCvLabelling) {
  cv::RNG rng(7);
  for (int trial = 0; trial < 40; ++trial) {
    // Odd widths exercise the word-at-a-time zero skipping at row ends.
    cv::Mat mask = cv::Mat::zeros(37 + trial, 61 + 3 * trial, CV_8UC1);
    const int blobs = rng.uniform(0, 25);
    for (int b = 0; b < blobs; ++b) {
      const cv::Point c(rng.uniform(0, mask.cols), rng.uniform(0, mask.rows));
      const cv::Size axes(rng.uniform(0, 9), rng.uniform(0, 6));
      cv::ellipse(mask, c, axes, rng.uniform(0.0, 180.0), 0, 360, cv::Scalar(255), -1);
    }
    // Salt: single pixels, diagonal neighbours included.
    for (int k = 0; k < 60; ++k) {
      mask.at<std::uint8_t>(rng.uniform(0, mask.rows), rng.uniform(0, mask.cols)) = 255;
    }
    SCOPED_TRACE(trial);
    expect_same_as_opencv(mask);
  }
}

TEST(RunComponents, DiagonalTouchJoinsAndAUShapeIsOneComponent) {
  cv::Mat mask = cv::Mat::zeros(8, 16, CV_8UC1);
  mask.at<std::uint8_t>(0, 0) = 255;
  mask.at<std::uint8_t>(1, 1) = 255;  // diagonal: same component
  // A U: two columns joined only at the bottom row (the two arms meet late).
  mask(cv::Rect(5, 0, 1, 6)).setTo(255);
  mask(cv::Rect(9, 0, 1, 6)).setTo(255);
  mask(cv::Rect(5, 6, 5, 1)).setTo(255);
  mask.at<std::uint8_t>(7, 15) = 1;  // any non-zero value is foreground
  RunComponents rc;
  rc.compute(mask);
  ASSERT_EQ(rc.components().size(), 3u);
  EXPECT_EQ(rc.components()[0].area, 2);
  EXPECT_EQ(rc.components()[1].area, 6 + 6 + 5);  // two arms of 6, the bottom row of 5
  EXPECT_EQ(rc.components()[1].left, 5);
  EXPECT_EQ(rc.components()[1].right, 9);
  EXPECT_EQ(rc.components()[2].area, 1);
  expect_same_as_opencv(mask);
}

TEST(RunComponents, EmptyAndFullMasks) {
  RunComponents rc;
  rc.compute(cv::Mat::zeros(10, 13, CV_8UC1));
  EXPECT_TRUE(rc.components().empty());
  cv::Mat full(10, 13, CV_8UC1, cv::Scalar(255));
  rc.compute(full);
  ASSERT_EQ(rc.components().size(), 1u);
  EXPECT_EQ(rc.components()[0].area, 130);
  EXPECT_DOUBLE_EQ(rc.components()[0].centroid_x, 6.0);
  EXPECT_DOUBLE_EQ(rc.components()[0].centroid_y, 4.5);
  EXPECT_THROW(rc.compute(cv::Mat::zeros(4, 4, CV_32F)), std::invalid_argument);
}

}  // namespace
}  // namespace ptz::tracking
