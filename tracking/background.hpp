// Background models behind one interface: OpenCV's MOG2, KNN and CNT (bgsegm) and our own
// ego-motion-compensated model (EgoBackground, see ego_background.hpp).
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "tracking/ego_motion.hpp"

namespace ptz::tracking {

// Per-pixel labels written by every background model (CV_8UC1, working size).
inline constexpr uint8_t kLabelBackground = 0;
inline constexpr uint8_t kLabelUnknown = 32;   // not enough history (new border region): never fg
inline constexpr uint8_t kLabelShadow = 127;   // darker copy of the background: not foreground
inline constexpr uint8_t kLabelForeground = 255;

enum class BackgroundMethod { kMog2, kKnn, kCnt, kOurs };
const char* to_string(BackgroundMethod method);
// Parses "mog2", "knn", "cnt", "ours"; throws std::invalid_argument naming the value otherwise.
BackgroundMethod background_method_from_string(const std::string& name);

// Options of our model. Intensities in grey levels (DN) of the 8-bit working image.
struct EgoBackgroundOptions {
  bool ego_motion = true;              // warp the model with the master's rotation
  double learning_rate = 0.02;         // background pixels: mean/variance update weight per frame
  double foreground_learning_rate = 0.002;  // foreground pixels are absorbed this slowly
  int min_age_frames = 4;              // samples before a pixel may be foreground (else unknown)
  double threshold_sigma = 3.5;        // foreground when |I - gain*mean| > threshold_sigma * sigma
  double min_sigma_dn = 2.5;           // floor of the per-pixel sigma
  double max_sigma_dn = 40.0;          // ceiling of the per-pixel sigma
  double initial_sigma_dn = 8.0;       // sigma of a pixel when it becomes mature
  double min_difference_dn = 10.0;     // and at least this absolute difference
  double registration_error_px = 0.5;  // expected misregistration: adds |grad mean| * this to sigma
  bool compensate_gain = true;         // global gain (lighting change) estimated every frame
  bool detect_shadows = false;         // label darker-by-a-ratio pixels as shadow
  double shadow_ratio_min = 0.5;       // shadow when ratio I / background is inside this range
  double shadow_ratio_max = 0.85;
  double canvas_padding = 0.5;         // stabilised canvas extends this fraction of the image each side
  int map_grid_step_px = 8;            // grid of exact ego-motion evaluation (working px)
  void check() const;                  // throws std::invalid_argument naming the bad field
};

// Options of the OpenCV peers (their own parameters, OpenCV defaults otherwise).
struct OpenCvBackgroundOptions {
  int history = 500;             // MOG2 / KNN
  double mog2_var_threshold = 16.0;
  double knn_dist2_threshold = 400.0;
  bool detect_shadows = true;    // MOG2 / KNN shadow labels (127) are mapped to kLabelShadow
  int cnt_min_pixel_stability = 15;
  int cnt_max_pixel_stability = 15 * 60;
  void check() const;
};

// A part of the scene the model must not learn: a tracked target's surroundings, so that a target
// that stops is not absorbed into the background (its edge pixels, flickering between foreground
// and background, would otherwise be learnt at the background rate and erode the blob within
// seconds). A direction in the world frame and the angular half-extents around it, horizontally
// and vertically in the image (rad).
struct HoldRegion {
  Eigen::Vector3d dir_in_world = Eigen::Vector3d::UnitY();
  double half_width_rad = 0.0;
  double half_height_rad = 0.0;
};

// A hold region's pixel box (centre, half-extents in px) can be formed in int without overflow:
// every value finite and within a few image sizes (a NaN size from a degenerate track, or a
// direction near 90 deg off the axis projected far outside, is skipped instead).
inline bool hold_box_in_range(const Eigen::Vector2d& centre_px, double half_width_px,
                              double half_height_px, cv::Size image) {
  const double w = 4.0 * image.width, h = 4.0 * image.height;
  return std::abs(centre_px.x()) < w && std::abs(centre_px.y()) < h && half_width_px >= 0.0 &&
         half_width_px < w && half_height_px >= 0.0 && half_height_px < h;
}

class BackgroundModel {
 public:
  virtual ~BackgroundModel() = default;
  // Regions held out of learning in every apply() until the next hold() call (pixels there are
  // classified as usual; mature ones keep their mean and variance). Only our model supports it:
  // the OpenCV peers' update cannot be masked, and they ignore it.
  virtual void hold(const std::vector<HoldRegion>& regions) { (void)regions; }
  // Classifies the working-scale grey image `gray` (CV_8UC1) taken with the master camera at
  // orientation `world_from_camera` (rotation), and updates the model. `labels` receives one of
  // the kLabel* values per pixel.
  virtual void apply(const cv::Mat& gray, const Eigen::Matrix3d& world_from_camera,
                     cv::Mat* labels) = 0;
  // The model's current background estimate in the last frame's image geometry (CV_8UC1, working
  // size); false when the model has none yet.
  virtual bool background_image(cv::Mat* out) const = 0;
  // True when the model is warped by the master's rotation (survives moves).
  virtual bool compensates_ego_motion() const = 0;
  virtual BackgroundMethod method() const = 0;
};

// The OpenCV peers ignore the rotation (OpenCV exposes no model state that could be warped).
std::unique_ptr<BackgroundModel> make_opencv_background(BackgroundMethod method,
                                                        const OpenCvBackgroundOptions& options);

}  // namespace ptz::tracking
