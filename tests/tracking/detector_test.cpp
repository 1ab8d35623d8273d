// Detector clean-up on synthetic frames: which blobs survive the opening, in and out of the held
// regions (tracked targets).
#include "tracking/detector.hpp"

#include <gtest/gtest.h>

#include <limits>
#include <opencv2/core.hpp>
#include <vector>

#include "core/camera.hpp"

namespace ptz::tracking {
namespace {

constexpr int kWidth = 640, kHeight = 400;  // full resolution; the detector works at 1/2

core::BrownConradyCamera make_camera() {
  core::Pinhole p;
  p.fx = p.fy = 550.0;
  p.cx = 319.5;
  p.cy = 199.5;
  return core::BrownConradyCamera(kWidth, kHeight, p, core::BrownConrady{});
}

// A still textured scene with sensor noise, and on it from frame `appear` on a dark rectangle of
// full-resolution pixels [x, x + w) x [y, y + h) (on even coordinates: whole working pixels).
// Returns the number of detections in the last frame whose centroid lies on the rectangle, give or
// take one working pixel (the labels come back from the stabilised canvas).
// With `held`, a hold region 12 px each side of the rectangle's centre is given from `appear` on,
// as the tracker gives it for a tracked target.
// `also` is painted too (not counted, not the hold's centre); `more_held` are held as well.
int detections_on_rectangle(const DetectorOptions& options, cv::Rect rect,
                            Eigen::Vector2d* centroid_px = nullptr, bool held = false,
                            cv::Rect also = {}, const std::vector<HoldRegion>& more_held = {}) {
  const core::BrownConradyCamera cam = make_camera();
  Detector detector(cam, {kWidth, kHeight}, PixelFormat::kMono8, options);
  HoldRegion region;
  region.dir_in_world =
      cam.unproject({rect.x + 0.5 * rect.width - 0.5, rect.y + 0.5 * rect.height - 0.5})
          .dir_in_camera;
  region.half_width_rad = region.half_height_rad = 12.0 / 550.0;
  cv::Mat scene(kHeight, kWidth, CV_8UC1);
  cv::RNG rng(7);
  rng.fill(scene, cv::RNG::UNIFORM, 90, 170);
  cv::Mat frame, noise(kHeight, kWidth, CV_16SC1);
  constexpr int kAppear = 40, kFrames = 50;
  // Around the rectangle, 2 px of slack, `also` not included.
  const cv::Rect near_rect(rect.x - 2, rect.y - 2, rect.width + 4, rect.height + 4);
  int on_rectangle = 0;
  for (int k = 0; k < kFrames; ++k) {
    rng.fill(noise, cv::RNG::NORMAL, 0, 2);
    scene.convertTo(frame, CV_16SC1);
    frame += noise;
    frame.convertTo(frame, CV_8UC1);
    if (k >= kAppear) frame(rect).setTo(20);
    if (k >= kAppear && also.area() > 0) frame(also).setTo(20);
    if (k == kAppear && (held || !more_held.empty())) {
      std::vector<HoldRegion> regions = more_held;
      if (held) regions.push_back(region);
      detector.hold(regions);
    }
    const auto& dets = detector.process(
        {frame, PixelFormat::kMono8, k * 33'000'000LL, Eigen::Matrix3d::Identity()});
    on_rectangle = 0;
    for (const Detection& d : dets) {
      if (near_rect.contains(cv::Point(static_cast<int>(d.centroid_px.x()),
                                       static_cast<int>(d.centroid_px.y())))) {
        ++on_rectangle;
        if (centroid_px != nullptr) *centroid_px = d.centroid_px;
      }
    }
  }
  return on_rectangle;
}

// The default scenario's car at the far end of its road (400 m) is ~6 x 2 working pixels. The
// 3x3 opening erases any blob two pixels high: the car vanished whenever its blob covered two rows,
// and a car that stopped so was lost. Held (tracked), the opening there is 2x2 and it stays; not
// held, it is still erased (clutter that thin stays out), and so it is with a held 3x3.
TEST(DetectorCleanUp, KeepsAHeldTargetTwoWorkingPixelsHigh) {
  const cv::Rect car(300, 200, 16, 4);  // 8 x 2 working pixels
  EXPECT_EQ(detections_on_rectangle(DetectorOptions{}, car, nullptr, true), 1);
  EXPECT_EQ(detections_on_rectangle(DetectorOptions{}, car, nullptr, false), 0);
  DetectorOptions three;
  three.held_open_size_px = 3;
  EXPECT_EQ(detections_on_rectangle(three, car, nullptr, true), 0);
}

// A held region the 3x3 opening leaves something in gets nothing from the 2x2 one: a target that
// survives keeps its usual mask, without extra fragments (on the benchmark's low_contrast
// sequence adding them everywhere in held regions cost MOTA 0.734 -> 0.635). Here a 2-pixel bar
// beside a surviving square, both in the region: the bar stays out.
TEST(DetectorCleanUp, AHeldRegionWithABlobLeftGetsNothingAdded) {
  const cv::Rect square(300, 200, 8, 8);  // 4 x 4 working pixels: survives the 3x3 opening
  const cv::Rect bar(300, 212, 12, 4);    // 6 x 2 working pixels, 2 below the square
  Eigen::Vector2d plain = Eigen::Vector2d::Zero(), held = Eigen::Vector2d::Zero();
  EXPECT_EQ(detections_on_rectangle(DetectorOptions{}, square, &plain, false, bar), 1);
  EXPECT_EQ(detections_on_rectangle(DetectorOptions{}, square, &held, true, bar), 1);
  EXPECT_EQ(detections_on_rectangle(DetectorOptions{}, bar, nullptr, true, square), 0);
  EXPECT_EQ(plain, held);
}

// What the opening is for: a lone working pixel and a one-pixel line are not blobs; without the
// opening they are (the blob floor, min_blob_area_px 4, lets the line through).
TEST(DetectorCleanUp, RemovesLonePixelsAndOnePixelLines) {
  const cv::Rect line(300, 200, 16, 2);  // 8 x 1 working pixels
  EXPECT_EQ(detections_on_rectangle(DetectorOptions{}, line), 0);
  DetectorOptions none;
  none.open_size_px = 0;
  EXPECT_EQ(detections_on_rectangle(none, line), 1);
}

// OpenCV opens with one anchor for the erosion and the dilation; with an even square that shifts
// every blob by a pixel. In the static model (no canvas resampling) a blob's centroid is exact.
TEST(DetectorCleanUp, TheOpeningDoesNotShiftABlob) {
  const cv::Rect square(300, 200, 20, 20);
  for (int size : {2, 3, 4}) {
    DetectorOptions o;
    o.ours.ego_motion = false;
    o.open_size_px = size;
    Eigen::Vector2d centroid = Eigen::Vector2d::Zero();
    ASSERT_EQ(detections_on_rectangle(o, square, &centroid), 1) << size;
    EXPECT_NEAR(centroid.x(), 309.5, 0.01) << size;
    EXPECT_NEAR(centroid.y(), 209.5, 0.01) << size;
  }
}

// A hold region whose pixel box cannot be formed in int (a NaN size from a degenerate track; a
// centre millions of pixels out, which the ego-motion canvas gives a direction near 90 deg off its
// axis) is skipped: the held target is kept as with its own region alone, and one not held is not.
TEST(DetectorCleanUp, AHoldRegionOutOfRangeIsSkipped) {
  HoldRegion nan_size;
  nan_size.dir_in_world = Eigen::Vector3d::UnitZ();
  nan_size.half_width_rad = std::numeric_limits<double>::quiet_NaN();
  nan_size.half_height_rad = 0.02;
  const cv::Rect car(300, 200, 16, 4);  // 8 x 2 working pixels: kept only when held
  EXPECT_EQ(detections_on_rectangle(DetectorOptions{}, car, nullptr, true, {}, {nan_size}), 1);
  EXPECT_EQ(detections_on_rectangle(DetectorOptions{}, car, nullptr, false, {}, {nan_size}), 0);
  const cv::Size image(320, 200);
  EXPECT_TRUE(hold_box_in_range({160, 100}, 6, 6, image));
  EXPECT_FALSE(hold_box_in_range({160, 100}, std::numeric_limits<double>::quiet_NaN(), 6, image));
  EXPECT_FALSE(hold_box_in_range({3.0e6, 100}, 6, 6, image));
  EXPECT_FALSE(hold_box_in_range({160, std::numeric_limits<double>::infinity()}, 6, 6, image));
  EXPECT_FALSE(hold_box_in_range({160, 100}, 6, 1e12, image));
  EXPECT_FALSE(hold_box_in_range({160, 100}, -1, 6, image));
}

TEST(DetectorCleanUp, RejectsAnOpeningOutOfRange) {
  DetectorOptions bad;
  bad.open_size_px = -1;
  EXPECT_THROW(bad.check(), std::invalid_argument);
  bad.open_size_px = 18;
  EXPECT_THROW(bad.check(), std::invalid_argument);
  bad.open_size_px = 3;
  bad.held_open_size_px = -1;
  EXPECT_THROW(bad.check(), std::invalid_argument);
}

}  // namespace
}  // namespace ptz::tracking
