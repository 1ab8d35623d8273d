// Our background model: per-pixel running mean and variance of the grey level, kept on a
// rotation-stabilised canvas so that the master's moves do not disturb it.
//
// The canvas is an equirectangular grid around a keyframe orientation of the master camera
// (angular pitch 1 / focal_px, so one canvas pixel is about one working pixel), padded by
// `canvas_padding` of the image on every side. Every frame the current image is resampled into the
// canvas through the exact lens model (unproject, rotate by keyframe_from_camera, map to the
// canvas); the model itself is never resampled while the view stays inside the canvas, so repeated
// warps do not blur it. When the view leaves the canvas, the canvas is re-anchored at the current
// orientation and the model resampled once. Canvas pixels that have never been seen, or seen fewer
// than min_age_frames times, are "unknown": they learn fast and are never foreground, so newly
// exposed border regions cannot produce false detections. The threshold adds the expected
// misregistration times the local gradient of the mean, which keeps textured edges quiet during
// moves, and a global gain estimated every frame absorbs lighting changes: the model learns each
// frame divided by it, so every mean stays at one reference brightness.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <vector>

#include "tracking/background.hpp"
#include "tracking/cpu_time.hpp"
#include "tracking/ego_motion.hpp"

namespace ptz::tracking {

class EgoBackground final : public BackgroundModel {
 public:
  EgoBackground(const WorkingCamera& camera, const EgoBackgroundOptions& options);

  void apply(const cv::Mat& gray, const Eigen::Matrix3d& world_from_camera,
             cv::Mat* labels) override;
  bool background_image(cv::Mat* out) const override;
  // background_image() over `rect` of the image only (CV_8UC1, rect's size); false before the
  // first frame or for a rect not inside the image.
  bool background_patch(cv::Rect rect, cv::Mat* out) const;
  // Takes the last frame's pixels under `mask` (image size, non-zero: absorb) into the model as
  // background at once: a ghost, the background a target left, stops being foreground. Only the
  // pixels of `where` (the mask's non-zero part lies inside it) are visited.
  void absorb(const cv::Mat& mask, cv::Rect where);
  bool compensates_ego_motion() const override { return options_.ego_motion; }
  void hold(const std::vector<HoldRegion>& regions) override { hold_regions_ = regions; }
  // Canvas rectangles the last apply() held (clipped to the view), for tests and diagnostics.
  const std::vector<cv::Rect>& held_rects() const { return hold_rects_; }
  BackgroundMethod method() const override { return BackgroundMethod::kOurs; }

  // Diagnostics.
  int reanchor_count() const { return reanchor_count_; }
  double last_gain() const { return gain_; }  // the last frame's brightness over the model's
  const cv::Mat& canvas_mean() const { return mean_; }
  // Per-stage thread CPU time of apply() (maps, warp, model, labels), when `on`: a few clock
  // reads per frame.
  void set_measure_stage_cpu(bool on) { measure_ = on; }
  // Stages of the last apply() (only maps_ns .. labels_ns and maps_rebuilt are written).
  const DetectorStageCpu& stage_cpu() const { return stage_cpu_; }

  // Canvas pixel of a direction in the keyframe camera frame, and back (unit direction).
  Eigen::Vector2d canvas_from_dir(const Eigen::Vector3d& dir_in_keyframe) const;
  Eigen::Vector3d dir_from_canvas(double u, double v) const;

 private:
  void anchor(const Eigen::Matrix3d& world_from_keyframe);
  void update_maps(const Eigen::Matrix3d& keyframe_from_camera);
  bool footprint_inside_canvas() const;
  double estimate_gain(const cv::Mat& warped) const;
  void update_label_index();  // from image_to_canvas_, rounded

  WorkingCamera camera_;
  EgoBackgroundOptions options_;
  cv::Size canvas_size_;
  double canvas_cu_ = 0.0, canvas_cv_ = 0.0;  // canvas pixel of the keyframe boresight

  bool initialised_ = false;
  Eigen::Matrix3d world_from_keyframe_ = Eigen::Matrix3d::Identity();
  Eigen::Matrix3d last_keyframe_from_camera_ = Eigen::Matrix3d::Zero();
  int reanchor_count_ = 0;
  double gain_ = 1.0;
  bool measure_ = false;
  DetectorStageCpu stage_cpu_;

  cv::Mat mean_, var_;  // CV_32FC1, canvas
  cv::Mat age_;         // CV_8UC1, canvas: samples seen, saturating at 255
  cv::Mat canvas_labels_;  // CV_8UC1, canvas

  std::vector<Eigen::Vector3d> image_grid_rays_;  // unit rays of the image grid (camera frame)
  GridLayout image_layout_;
  cv::Mat image_to_canvas_;       // CV_32FC2, working image size: canvas coordinates
  cv::Rect roi_;                  // canvas footprint of the current view
  cv::Mat canvas_to_image_;       // CV_32FC2, roi size: working image coordinates
  cv::Mat roi_valid_;             // CV_8UC1, roi size: the canvas pixel is inside the image
  cv::Mat fixed_a1_, fixed_a2_;   // fixed-point canvas -> image map for a still master
  // CV_32SC1, working image size: element index into canvas_labels_ of each image pixel's nearest
  // canvas pixel (the float map rounded), -1 outside the canvas, for a moving and a still master
  // alike. The labels go back to the image by this gather (a nearest-neighbour remap without the
  // per-pixel coordinate work). Not OpenCV's nearest remap through the fixed-point map: in 4.6 it
  // rounds the wrong way on both axes (opencv/opencv#24106), which moved a still master's blobs
  // by 0.5-1 working pixel.
  cv::Mat label_index_;
  bool fixed_maps_valid_ = false;
  bool maps_reused_ = false;
  cv::Mat warped_;  // CV_8UC1, roi size
  cv::Mat grid_, roi_grid_, anchor_grid_;  // exact evaluations: image, view footprint, canvas
  // Storage the dense maps are views into (interpolate_grid), and the spare model buffers the
  // re-anchoring resamples into: all allocated at construction.
  cv::Mat image_map_storage_, anchor_map_storage_;
  cv::Mat mean_spare_, var_spare_, age_spare_;
  std::vector<HoldRegion> hold_regions_;
  std::vector<cv::Rect> hold_rects_;           // canvas, inside the roi
  std::vector<cv::Mat> hold_mean_, hold_var_;  // the model there before this frame's update
  cv::Mat hold_mature_;
  void save_held(const Eigen::Matrix3d& world_from_camera);
  void restore_held();
  std::vector<float> row_old_, row_up_old_;  // the mean before the update: this row, the one above
  // Canvas-sized buffers the roi-sized maps above are views into: a moving master changes the
  // roi every frame, and a fresh buffer each time costs page faults (milliseconds here).
  cv::Mat canvas_to_image_storage_, roi_valid_storage_, warped_storage_;
};

}  // namespace ptz::tracking
