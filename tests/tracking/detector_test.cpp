// Detector clean-up on synthetic frames: which blobs survive the opening, in and out of the held
// regions (tracked targets).
#include "tracking/detector.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <limits>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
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
// take one working pixel.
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

// The same through the stabilised canvas (ego_motion, the default): a still master's labels come
// back from the canvas pixel nearest each image pixel. OpenCV 4.6's nearest remap through a
// fixed-point map, which they came back by before, put this blob one working pixel up and left
// (centroid 307.5, 207.5).
TEST(DetectorCleanUp, AStillMastersBlobComesBackFromTheCanvasWhereItIs) {
  const cv::Rect square(300, 200, 20, 20);
  Eigen::Vector2d centroid = Eigen::Vector2d::Zero();
  ASSERT_EQ(detections_on_rectangle(DetectorOptions{}, square, &centroid), 1);
  EXPECT_NEAR(centroid.x(), 309.5, 0.01);
  EXPECT_NEAR(centroid.y(), 209.5, 0.01);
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

// A smooth textured scene (blurred noise: a few DN per pixel of gradient, as grass or tarmac) with
// a dark 20 x 12 px target at `at` until frame `leave`, then at `to`. The model starts with the
// target in view, so it leaves a ghost behind. Returns the detections of the last frame within
// 12 px of `at` and of `to`.
struct GhostRun {
  int at_start = 0, at_end = 0;  // last frame: detections on the ghost, on the target
  int absorbed = 0;              // Detector::ghosts_absorbed()
};
// A smooth random ground (seeded), each frame with fresh sensor noise (1.5 DN).
class SmoothScene {
 public:
  SmoothScene() : rng_(11), noise_(kHeight, kWidth, CV_16SC1) {
    cv::Mat random(kHeight, kWidth, CV_8UC1);
    rng_.fill(random, cv::RNG::UNIFORM, 60, 200);
    cv::GaussianBlur(random, scene_, {0, 0}, 4.0);
  }
  // The next frame; the caller may paint on it until the following call.
  cv::Mat next_frame() {
    rng_.fill(noise_, cv::RNG::NORMAL, 0, 1.5);
    scene_.convertTo(frame_, CV_16SC1);
    frame_ += noise_;
    frame_.convertTo(frame_, CV_8UC1);
    return frame_;
  }

 private:
  cv::RNG rng_;
  cv::Mat scene_, noise_, frame_;
};

GhostRun run_ghost(const DetectorOptions& options, cv::Point at, cv::Point to) {
  const core::BrownConradyCamera cam = make_camera();
  Detector detector(cam, {kWidth, kHeight}, PixelFormat::kMono8, options);
  SmoothScene scene;
  constexpr int kLeave = 40, kFrames = 55;
  GhostRun run;
  for (int k = 0; k < kFrames; ++k) {
    cv::Mat frame = scene.next_frame();
    frame(cv::Rect(k < kLeave ? at : to, cv::Size(20, 12))).setTo(20);
    const auto& dets = detector.process(
        {frame, PixelFormat::kMono8, k * 33'000'000LL, Eigen::Matrix3d::Identity()});
    run.at_start = run.at_end = 0;
    for (const Detection& d : dets) {
      const Eigen::Vector2d c = d.centroid_px;
      if ((c - Eigen::Vector2d(at.x + 10, at.y + 6)).norm() < 12) ++run.at_start;
      if ((c - Eigen::Vector2d(to.x + 10, to.y + 6)).norm() < 12) ++run.at_end;
    }
  }
  run.absorbed = detector.ghosts_absorbed();
  return run;
}

// The ghost a target leaves where the model first saw it: the frame shows the ground there, the
// model still the target's outline. Taken into the background, it is not reported; without the
// test it still is 15 frames on. The target where it went is kept either way.
TEST(DetectorGhosts, TheGhostATargetLeavesIsAbsorbedAndTheTargetKept) {
  const cv::Point at(200, 150), to(420, 250);
  const GhostRun with = run_ghost(DetectorOptions{}, at, to);
  DetectorOptions off;
  off.ghost_edge_ratio = 0.0;
  const GhostRun without = run_ghost(off, at, to);
  EXPECT_EQ(without.at_start, 1);
  EXPECT_EQ(without.absorbed, 0);
  EXPECT_EQ(with.at_start, 0);
  EXPECT_GE(with.absorbed, 1);
  EXPECT_EQ(with.at_end, 1);
  EXPECT_EQ(without.at_end, 1);
}

// A target in view when the model starts, then driving off slowly (1 px a frame): the ghost it
// leaves grows behind it and touches it for many frames, and the target's edge next to it raises
// the frame's edge sum over the ghost's whole outline. Pixel by pixel most of that outline has
// faded. Returns the frames from `kStartMoving` on with a detection on the start position.
int frames_with_trailing_ghost(const DetectorOptions& options, int* target_frames) {
  const core::BrownConradyCamera cam = make_camera();
  Detector detector(cam, {kWidth, kHeight}, PixelFormat::kMono8, options);
  SmoothScene scene;
  constexpr int kStartMoving = 30, kFrames = 70;
  const cv::Point at(200, 150);
  int ghost_frames = 0;
  *target_frames = 0;
  for (int k = 0; k < kFrames; ++k) {
    cv::Mat frame = scene.next_frame();
    const int x = at.x + std::max(0, k - kStartMoving);
    frame(cv::Rect(x, at.y, 20, 12)).setTo(20);
    const auto& dets = detector.process(
        {frame, PixelFormat::kMono8, k * 33'000'000LL, Eigen::Matrix3d::Identity()});
    if (k < kStartMoving) continue;
    bool ghost = false, target = false;
    for (const Detection& d : dets) {
      const Eigen::Vector2d c = d.centroid_px;
      if (c.x() < at.x + 12 && std::abs(c.y() - (at.y + 6)) < 8) ghost = true;
      if (std::abs(c.x() - (x + 10)) < 4 && std::abs(c.y() - (at.y + 6)) < 4) target = true;
    }
    ghost_frames += ghost ? 1 : 0;
    *target_frames += target ? 1 : 0;
  }
  return ghost_frames;
}

TEST(DetectorGhosts, AGhostTrailingItsTargetIsAbsorbed) {
  int target_with = 0, target_without = 0;
  const int with = frames_with_trailing_ghost(DetectorOptions{}, &target_with);
  DetectorOptions sum_only;
  sum_only.ghost_outline_fraction = 1.0;
  const int without = frames_with_trailing_ghost(sum_only, &target_without);
  std::printf("trailing ghost: %d frames (sum only: %d); target %d / %d frames\n", with, without,
              target_with, target_without);
  // Measured (seeded): 4 and 10 frames with the ghost; the target found in 27 and 16 frames (the
  // ghost merged with it in the others).
  EXPECT_LE(with, 5);
  EXPECT_GE(without, 9);
  EXPECT_GE(target_with, target_without + 5);
}

// The outline's edge strength: a dark square on a flat frame has its edges in the frame; over a
// flat background, none there.
TEST(DetectorGhosts, OutlineEdgesAreReadOnTheBlobsInnerBoundary) {
  cv::Mat fg = cv::Mat::zeros(20, 20, CV_8UC1), frame(20, 20, CV_8UC1, cv::Scalar(100));
  const cv::Rect square(5, 5, 6, 6);
  fg(square).setTo(255);
  frame(square).setTo(40);
  const cv::Mat background(20, 20, CV_8UC1, cv::Scalar(100));
  const OutlineEdges e = outline_edges(fg, frame, background, square, 0.25, 6.0);
  EXPECT_EQ(e.pixels, 20);  // the 6 x 6 square's ring
  // Side pixels see the step in one direction (60 / 2 = 30 DN), corners in both (60 DN).
  EXPECT_NEAR(e.frame, 16 * 30.0 + 4 * 60.0, 1e-9);
  EXPECT_EQ(e.background, 0.0);
  EXPECT_EQ(e.ghost_pixels, 0);  // no edge in the background: nothing has faded
  const OutlineEdges swapped = outline_edges(fg, background, frame, square, 0.25, 6.0);
  EXPECT_EQ(swapped.frame, 0.0);
  EXPECT_NEAR(swapped.background, e.frame, 1e-9);
  EXPECT_EQ(swapped.ghost_pixels, 20);  // every outline pixel's edge has faded from the frame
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
  bad.held_open_size_px = 2;
  bad.ghost_edge_ratio = 1.5;
  EXPECT_THROW(bad.check(), std::invalid_argument);
  bad.ghost_edge_ratio = 0.25;
  bad.ghost_min_edge_dn = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(bad.check(), std::invalid_argument);
}

}  // namespace
}  // namespace ptz::tracking
