#include "tracking/ego_motion.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "core/angles.hpp"
#include "tracking/ego_background.hpp"

namespace ptz::tracking {
namespace {

core::BrownConradyCamera make_camera() {
  core::Pinhole p;
  p.fx = p.fy = 550.0;
  p.cx = 321.3;
  p.cy = 198.2;
  return core::BrownConradyCamera(640, 400, p, core::BrownConrady{-0.08, 0.01, 0.0, 0.0005, -0.0003});
}

TEST(PoseBuffer, InterpolatesJointsToTheExposureTime) {
  PoseBuffer buffer{core::GimbalKinematics()};
  EXPECT_FALSE(buffer.joints_at(0).has_value());
  ASSERT_TRUE(buffer.push({1'000, {core::kPi - 0.01, 0.1}}));
  ASSERT_TRUE(buffer.push({2'000, {-core::kPi + 0.01, 0.3}}));  // pan crosses +-pi
  EXPECT_FALSE(buffer.push({1'500, {0.0, 0.0}}));                // out of order
  const auto j = buffer.joints_at(1'500);
  ASSERT_TRUE(j.has_value());
  EXPECT_NEAR(core::angle_diff(j->pan_rad, core::kPi), 0.0, 1e-12);
  EXPECT_NEAR(j->tilt_rad, 0.2, 1e-12);
  EXPECT_FALSE(buffer.joints_at(500).has_value());
  EXPECT_TRUE(buffer.joints_at(2'000 + 10'000'000).has_value());   // short hold
  EXPECT_FALSE(buffer.joints_at(2'000 + 30'000'000).has_value());  // too far ahead
  const auto r = buffer.world_from_camera_at(2'000);
  ASSERT_TRUE(r.has_value());
  EXPECT_NEAR((*r * Eigen::Vector3d::UnitZ() -
               core::GimbalKinematics().world_from_camera({-core::kPi + 0.01, 0.3}).linear() *
                   Eigen::Vector3d::UnitZ()).norm(), 0.0, 1e-12);
}

TEST(FillGridMap, InterpolatesExactlyBetweenGridPoints) {
  const cv::Rect roi(5, 3, 61, 37);
  cv::Mat map, grid;
  // An affine function is reproduced exactly by bilinear interpolation.
  fill_grid_map(roi, 8,
                [](double x, double y) -> std::optional<Eigen::Vector2d> {
                  return Eigen::Vector2d(0.5 * x + 0.1 * y + 3.0, -0.2 * x + 2.0 * y);
                },
                &map, &grid);
  ASSERT_EQ(map.size(), roi.size());
  for (int y = 0; y < roi.height; ++y) {
    for (int x = 0; x < roi.width; ++x) {
      const double X = roi.x + x, Y = roi.y + y;
      const cv::Vec2f v = map.at<cv::Vec2f>(y, x);
      ASSERT_NEAR(v[0], 0.5 * X + 0.1 * Y + 3.0, 1e-3);
      ASSERT_NEAR(v[1], -0.2 * X + 2.0 * Y, 1e-3);
    }
  }
}

TEST(WorkingCamera, RotationMapAgreesWithTheLensModel) {
  // Pixel -> ray -> rotate -> pixel through the grid map matches the exact evaluation.
  const core::BrownConradyCamera cam = make_camera();
  const WorkingCamera wc(cam, 0.5, {320, 200});
  const Eigen::Matrix3d r =
      Eigen::AngleAxisd(core::deg_to_rad(3.0), Eigen::Vector3d::UnitY()).toRotationMatrix();
  auto exact = [&](double x, double y) -> std::optional<Eigen::Vector2d> {
    const auto ray = wc.unproject({x, y});
    if (!ray.ok()) return std::nullopt;
    return wc.project(r * ray.dir_in_camera);
  };
  cv::Mat map, grid;
  fill_grid_map(cv::Rect(0, 0, 320, 200), 8, exact, &map, &grid);
  double worst = 0.0;
  for (int y = 0; y < 200; y += 7) {
    for (int x = 0; x < 320; x += 7) {
      const auto e = exact(x, y);
      ASSERT_TRUE(e.has_value());
      const cv::Vec2f v = map.at<cv::Vec2f>(y, x);
      worst = std::max(worst, std::hypot(v[0] - e->x(), v[1] - e->y()));
    }
  }
  EXPECT_LT(worst, 0.02);
}

TEST(EgoBackground, CanvasCoordinatesRoundTrip) {
  const core::BrownConradyCamera cam = make_camera();
  const WorkingCamera wc(cam, 0.5, {320, 200});
  const EgoBackground bg(wc, EgoBackgroundOptions{});
  for (double u : {0.0, 100.0, 321.7, 639.0}) {
    for (double v : {0.0, 55.5, 399.0}) {
      const Eigen::Vector3d d = bg.dir_from_canvas(u, v);
      EXPECT_NEAR(d.norm(), 1.0, 1e-12);
      const Eigen::Vector2d back = bg.canvas_from_dir(d);
      EXPECT_NEAR(back.x(), u, 1e-9);
      EXPECT_NEAR(back.y(), v, 1e-9);
    }
  }
}

// A dark square appears on a still scene and stays. Unheld, the foreground rate absorbs it
// within ~1000 frames; held (a region over it, as Tracker::hold_regions() gives for its track)
// it stays foreground. Both with the stabilised canvas and with the static model.
TEST(EgoBackground, AHeldRegionIsNotLearnt) {
  const core::BrownConradyCamera cam = make_camera();
  const WorkingCamera wc(cam, 0.5, {320, 200});
  const Eigen::Matrix3d world_from_camera =
      Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitY()).toRotationMatrix();
  cv::Mat scene(200, 320, CV_8UC1);
  for (int y = 0; y < scene.rows; ++y) {
    for (int x = 0; x < scene.cols; ++x)
      scene.at<uint8_t>(y, x) = static_cast<uint8_t>(90 + (x + 2 * y) % 40);
  }
  cv::Mat with_square = scene.clone();
  const cv::Rect square(200, 100, 10, 10);
  with_square(square).setTo(20);
  const Eigen::Vector2d centre(204.5, 104.5);
  HoldRegion region;
  region.dir_in_world = world_from_camera * wc.unproject(centre).dir_in_camera;
  region.half_width_rad = region.half_height_rad = 8.0 / wc.focal_px();

  for (const bool ego : {true, false}) {
    EgoBackgroundOptions o;
    o.ego_motion = ego;
    EgoBackground unheld(wc, o), held(wc, o);
    held.hold({region});
    cv::Mat labels;
    for (int k = 0; k < 20; ++k) {
      unheld.apply(scene, world_from_camera, &labels);
      held.apply(scene, world_from_camera, &labels);
    }
    // Held from the first frame on, the pixels still bootstrapped: background, not unknown.
    EXPECT_EQ(cv::countNonZero(labels(square) != kLabelBackground), 0) << "ego " << ego;
    ASSERT_EQ(held.held_rects().size(), 1u);
    const cv::Rect rect = held.held_rects()[0];
    // The square's pixels in the canvas lie inside the held rectangle.
    const Eigen::Vector2d c =
        ego ? held.canvas_from_dir(world_from_camera.transpose() * region.dir_in_world) : centre;
    EXPECT_TRUE(rect.contains(cv::Point(static_cast<int>(c.x() - 5), static_cast<int>(c.y() - 5))))
        << "ego " << ego << " rect " << rect;
    EXPECT_TRUE(rect.contains(cv::Point(static_cast<int>(c.x() + 5), static_cast<int>(c.y() + 5))))
        << "ego " << ego << " rect " << rect;
    EXPECT_LE(rect.width, 19);
    int unheld_fg = 0, held_fg = 0, first_fg = -1;
    for (int k = 0; k < 1200; ++k) {
      unheld.apply(with_square, world_from_camera, &labels);
      unheld_fg = cv::countNonZero(labels(square) == kLabelForeground);
      held.apply(with_square, world_from_camera, &labels);
      held_fg = cv::countNonZero(labels(square) == kLabelForeground);
      if (k == 0) first_fg = held_fg;
    }
    // (The canvas's bilinear warp blends the square's edge ring: not all of it is foreground at
    // first.)
    EXPECT_GE(first_fg, square.area() * 8 / 10) << "ego " << ego;
    EXPECT_LT(unheld_fg, 10) << "ego " << ego;
    EXPECT_EQ(held_fg, first_fg) << "ego " << ego;
    // Released: learnt like any parked object from then on.
    held.hold({});
    for (int k = 0; k < 1200; ++k) held.apply(with_square, world_from_camera, &labels);
    EXPECT_LT(cv::countNonZero(labels(square) == kLabelForeground), 10) << "ego " << ego;
  }
}

// A smooth texture fixed in the world, seen through the lens at a rotation about the camera's y
// axis, at a global gain, with 1.5 DN of noise.
class TexturedWorld {
 public:
  explicit TexturedWorld(const WorkingCamera& wc) : rays_(kWidth * kHeight) {
    for (int y = 0; y < kHeight; ++y) {
      for (int x = 0; x < kWidth; ++x) rays_[y * kWidth + x] = wc.unproject({x, y}).dir_in_camera;
    }
  }
  static Eigen::Matrix3d rotation(double yaw) {
    return Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitY()).toRotationMatrix();
  }
  cv::Mat render(double yaw, double gain) {
    const Eigen::Matrix3d r = rotation(yaw);
    cv::Mat img(kHeight, kWidth, CV_8UC1);
    for (int y = 0; y < kHeight; ++y) {
      for (int x = 0; x < kWidth; ++x) {
        const Eigen::Vector3d d = r * rays_[y * kWidth + x];
        const double az = std::atan2(d.x(), d.z()), el = std::asin(d.y());
        const double level = 110.0 + 35.0 * std::sin(40.0 * az) * std::cos(30.0 * el) +
                             20.0 * std::sin(13.0 * az + 17.0 * el);
        img.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(gain * level + rng_.gaussian(1.5));
      }
    }
    return img;
  }
  static constexpr int kWidth = 320, kHeight = 200;

 private:
  std::vector<Eigen::Vector3d> rays_;
  cv::RNG rng_{7};
};

// The textured world through the test lens at 1/2 scale, and a default model.
class EgoBackgroundLighting : public ::testing::Test {
 protected:
  const core::BrownConradyCamera cam_ = make_camera();
  const WorkingCamera wc_{cam_, 0.5, {TexturedWorld::kWidth, TexturedWorld::kHeight}};
  TexturedWorld world_{wc_};
  EgoBackground bg_{wc_, EgoBackgroundOptions{}};
  cv::Mat labels_;
};

// The scene's brightness falls to 0.7 over 40 frames while the master pans away and back (the
// `lighting_change` sequence's case). Pixels first seen at different brightnesses must still agree
// with one global gain: the model keeps every mean at one reference brightness. Until 2026-12-24
// it learnt the raw frames: 4115 pixels foreground at the worst frame, and the benchmark's
// lighting_change had 8 false tracks per move.
TEST_F(EgoBackgroundLighting, AGainRampDuringAPanGivesNoForeground) {
  int worst_fg = 0, worst_frame = -1;
  for (int k = 0; k < 170; ++k) {
    // Still for 30 frames, 0.3 rad right in 60, back in 60, still for 20.
    const double yaw = k < 30    ? 0.0
                       : k < 90  ? 0.005 * (k - 30)
                       : k < 150 ? 0.3 - 0.005 * (k - 90)
                                 : 0.0;
    const double gain = 1.0 - 0.3 * std::clamp((k - 40) / 40.0, 0.0, 1.0);
    bg_.apply(world_.render(yaw, gain), TexturedWorld::rotation(yaw), &labels_);
    const int fg = cv::countNonZero(labels_ == kLabelForeground);
    if (k >= 30 && fg > worst_fg) {
      worst_fg = fg;
      worst_frame = k;
    }
  }
  EXPECT_NEAR(bg_.last_gain(), 0.7, 0.01);
  // No more than 0.2 % of the image in any frame (noise at the threshold).
  EXPECT_LE(worst_fg, TexturedWorld::kWidth * TexturedWorld::kHeight / 500)
      << "frame " << worst_frame;
}

// Ten black frames (a lens cap, a camera reset) and the scene again. Black, every pixel is an
// outlier of the gain's fit: the gain stays, the frames are foreground (the blackout is seen), and
// the foreground rate keeps the model; the scene's return is background at once.
TEST_F(EgoBackgroundLighting, ARunOfBlackFramesIsForgottenAtOnce) {
  const cv::Mat black = cv::Mat::zeros(TexturedWorld::kHeight, TexturedWorld::kWidth, CV_8UC1);
  for (int k = 0; k < 30; ++k)
    bg_.apply(world_.render(0.0, 1.0), TexturedWorld::rotation(0.0), &labels_);
  const int pixels = TexturedWorld::kWidth * TexturedWorld::kHeight;
  for (int k = 0; k < 10; ++k) {
    bg_.apply(black, TexturedWorld::rotation(0.0), &labels_);
    EXPECT_GT(cv::countNonZero(labels_ == kLabelForeground), pixels * 9 / 10)
        << "black frame " << k;
  }
  EXPECT_NEAR(bg_.last_gain(), 1.0, 0.01) << "kept through the black frames";
  for (int k = 0; k < 3; ++k) {
    bg_.apply(world_.render(0.0, 1.0), TexturedWorld::rotation(0.0), &labels_);
    EXPECT_LE(cv::countNonZero(labels_ == kLabelForeground), 20) << "frame " << k << " back";
  }
  EXPECT_NEAR(bg_.last_gain(), 1.0, 0.03);
}

TEST(EgoBackgroundOptions, RejectBadValues) {
  EgoBackgroundOptions o;
  o.learning_rate = 1.5;
  EXPECT_THROW(o.check(), std::invalid_argument);
  o = EgoBackgroundOptions{};
  o.shadow_ratio_min = 0.9;
  EXPECT_THROW(o.check(), std::invalid_argument);
}

}  // namespace
}  // namespace ptz::tracking
