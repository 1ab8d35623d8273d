#include "tracking/image_input.hpp"

#include <gtest/gtest.h>

#include <opencv2/core.hpp>

namespace ptz::tracking {
namespace {

TEST(ImageInput, BayerGreenQuadsMatchTheGreyScene) {
  cv::Mat gray(64, 96, CV_8UC1);
  cv::randu(gray, 0, 255);
  // Make 2x2 quads uniform so the green average equals the scene.
  for (int y = 0; y < gray.rows; y += 2) {
    for (int x = 0; x < gray.cols; x += 2) {
      const uint8_t v = gray.at<uint8_t>(y, x);
      gray.at<uint8_t>(y, x + 1) = gray.at<uint8_t>(y + 1, x) = gray.at<uint8_t>(y + 1, x + 1) = v;
    }
  }
  cv::Mat rggb = gray.clone(), grbg = gray.clone();
  for (int y = 0; y < gray.rows; y += 2) {
    for (int x = 0; x < gray.cols; x += 2) {
      rggb.at<uint8_t>(y, x) = 7;        // red
      rggb.at<uint8_t>(y + 1, x + 1) = 3;  // blue
      grbg.at<uint8_t>(y, x + 1) = 7;
      grbg.at<uint8_t>(y + 1, x) = 3;
    }
  }
  cv::Mat a, b, half;
  EXPECT_DOUBLE_EQ(to_working_gray(rggb, PixelFormat::kBayerRG8, 1.0, &a), 0.5);
  EXPECT_DOUBLE_EQ(to_working_gray(grbg, PixelFormat::kBayerGR8, 0.5, &b), 0.5);
  to_working_gray(gray, PixelFormat::kMono8, 0.5, &half);
  EXPECT_EQ(cv::norm(a, half, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(b, half, cv::NORM_INF), 0.0);
  cv::Mat quarter;
  EXPECT_DOUBLE_EQ(to_working_gray(rggb, PixelFormat::kBayerRG8, 0.25, &quarter), 0.25);
  EXPECT_EQ(quarter.size(), cv::Size(24, 16));
}

TEST(ImageInput, RejectsBadInput) {
  cv::Mat out;
  EXPECT_THROW(to_working_gray(cv::Mat(), PixelFormat::kMono8, 1.0, &out), std::invalid_argument);
  EXPECT_THROW(to_working_gray(cv::Mat(8, 8, CV_8UC1), PixelFormat::kMono8, 1.5, &out),
               std::invalid_argument);
  EXPECT_THROW(to_working_gray(cv::Mat(8, 8, CV_16UC1), PixelFormat::kMono8, 1.0, &out),
               std::invalid_argument);
}

// The daemon maps a camera's configured pixel format name to the detector's input with this.
TEST(ImageInput, PixelFormatNamesRoundTrip) {
  for (const PixelFormat f : {PixelFormat::kMono8, PixelFormat::kBayerRG8, PixelFormat::kBayerGR8,
                              PixelFormat::kBayerGB8, PixelFormat::kBayerBG8}) {
    EXPECT_EQ(pixel_format_from_string(to_string(f)), f) << to_string(f);
  }
  EXPECT_THROW(pixel_format_from_string("Mono16"), std::invalid_argument);
  EXPECT_THROW(pixel_format_from_string(""), std::invalid_argument);
}

}  // namespace
}  // namespace ptz::tracking
