// Detection on master frames: grey working image -> background model (ego-motion compensated) ->
// clean-up -> blobs with size limits -> detections with world azimuth/elevation.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <vector>

#include "core/angles.hpp"
#include "core/camera.hpp"
#include "tracking/background.hpp"
#include "tracking/cpu_time.hpp"
#include "tracking/ego_motion.hpp"
#include "tracking/image_input.hpp"
#include "tracking/run_components.hpp"

namespace ptz::tracking {

struct DetectorOptions {
  BackgroundMethod method = BackgroundMethod::kOurs;
  double scale = 0.5;  // working scale of the full-resolution frame, (0, 1]
  EgoBackgroundOptions ours;
  OpenCvBackgroundOptions opencv;
  // Clean-up of the foreground mask (working pixels): opening removes speckle, closing fills holes.
  // The opening's square is open_size_px on a side (0 or 1: none); inside the held regions
  // (hold(): tracked targets) held_open_size_px. The 3 x 3 square erases a target two pixels high,
  // a car at 400 m, and a car that stopped so was lost; 2 x 2 everywhere let clutter through.
  int open_size_px = 3;
  int held_open_size_px = 2;
  int close_radius_px = 1;
  // Blob size limits from the expected targets: a target of extent [target_size_min_m,
  // target_size_max_m] seen at a range in [range_min_m, range_max_m].
  double target_size_min_m = 0.5;
  double target_size_max_m = 30.0;
  double range_min_m = 30.0;
  double range_max_m = 3000.0;
  double min_fill = 0.3;       // blob area / bounding-box area of the smallest accepted blob
  int min_blob_area_px = 4;    // absolute floor (working pixels) against noise
  int max_detections = 64;     // largest blobs kept per frame
  // Ghosts (the background a target left, e.g. one in view when the model started): a blob
  // outside the held regions whose outline has less than ghost_edge_ratio of the edge strength in
  // this frame that it has in the background model, at least ghost_min_edge_dn there on average
  // (the model still holds the target's outline), is taken into the background at once
  // (EgoBackground::absorb) and not reported. So is one on at least ghost_outline_fraction of
  // whose outline pixels the same holds pixel by pixel: the ghost a target has just left touches
  // the target, whose edge raises the frame's sum on that side only. Our model only (method
  // kOurs). ghost_edge_ratio 0 turns both tests off.
  double ghost_edge_ratio = 0.25;
  double ghost_min_edge_dn = 6.0;
  double ghost_outline_fraction = 0.6;
  // Profile: thread CPU time per stage of every frame (Detector::stage_cpu(); about ten clock
  // reads per frame). Off in service.
  bool measure_stage_cpu = false;
  void check() const;          // throws std::invalid_argument naming the field
};

// One master frame with the master's orientation at its exposure mid-point.
struct MasterFrame {
  cv::Mat image;  // CV_8UC1, full resolution (Mono8 or raw Bayer)
  PixelFormat format = PixelFormat::kMono8;
  int64_t exposure_ns = 0;  // steady_clock ns, exposure mid-point
  Eigen::Matrix3d world_from_camera = Eigen::Matrix3d::Identity();  // rotation at exposure
};

struct Detection {
  int64_t time_ns = 0;
  Eigen::Vector2d centroid_px = Eigen::Vector2d::Zero();  // full-resolution pixel
  cv::Rect2d box_px;                                       // full-resolution pixels
  double area_px = 0.0;                                    // full-resolution pixels
  Eigen::Vector3d dir_in_world = Eigen::Vector3d::UnitY();
  core::AzEl az_el;
  double angular_width_rad = 0.0, angular_height_rad = 0.0;
  double centroid_sigma_rad = 0.0;  // 1-sigma angular uncertainty of the centroid
};

class EgoBackground;

// Edge strength along a blob's inner boundary (its pixels with a 4-neighbour outside it): the
// sums of |central-difference gradient| of `frame` and of `background` there, and the number of
// those pixels whose background edge is at least `min_edge_dn` and their frame edge below
// `edge_ratio` of it. `fg` is the mask (non-zero: blob), all three the same size; only the pixels
// of `box` are visited.
struct OutlineEdges {
  double frame = 0.0, background = 0.0;  // DN summed over the outline
  int pixels = 0;
  int ghost_pixels = 0;  // outline pixels that look like a ghost's
};
OutlineEdges outline_edges(const cv::Mat& fg, const cv::Mat& frame, const cv::Mat& background,
                           cv::Rect box, double edge_ratio, double min_edge_dn);

class Detector {
 public:
  Detector(const core::CameraModel& camera, cv::Size full_size, PixelFormat format,
           const DetectorOptions& options);

  // Detects moving targets in `frame` (same size and format as configured). Returns detections
  // sorted by decreasing area. Never throws for frames of the configured geometry.
  const std::vector<Detection>& process(const MasterFrame& frame);

  // Labels of the last frame as the background model wrote them (kLabel*), working size.
  const cv::Mat& labels() const { return raw_labels_; }
  // Foreground after clean-up (255 / 0), before the blob size limits, working size.
  const cv::Mat& foreground() const { return fg_; }
  // Foreground mask of the accepted blobs only (255 / 0), working size.
  const cv::Mat& blob_mask() const { return blob_mask_; }
  // The background model's estimate for the last frame, resized to full resolution (for slave
  // templates); false when the model has none yet.
  bool background_full(cv::Mat* out) const;
  const WorkingCamera& working_camera() const { return *working_; }
  const BackgroundModel& background() const { return *background_; }
  // Regions the background model must not learn from the next frame on (the tracked targets:
  // Tracker::hold_regions()); see HoldRegion.
  void hold(const std::vector<HoldRegion>& regions) {
    held_ = regions;
    background_->hold(regions);
  }
  double min_blob_area_px() const { return min_area_; }
  // Per-stage thread CPU time of the last process() (zeros unless measure_stage_cpu).
  const DetectorStageCpu& stage_cpu() const { return stage_cpu_; }
  double max_blob_area_px() const { return max_area_; }
  // Blobs taken into the background as ghosts since construction.
  int ghosts_absorbed() const { return ghosts_absorbed_; }

 private:
  // Takes the accepted blobs that are ghosts into the background; their accepted_ entry -> -1.
  void absorb_ghosts(const std::vector<ComponentStats>& blobs);

  DetectorOptions options_;
  PixelFormat format_;
  cv::Size full_size_;
  std::unique_ptr<WorkingCamera> working_;
  std::unique_ptr<BackgroundModel> background_;
  double min_area_ = 0.0, max_area_ = 0.0;  // working pixels
  cv::Mat gray_, raw_labels_, fg_, blob_mask_;
  RunComponents components_;
  std::vector<int> accepted_;       // component indices kept this frame
  std::vector<std::uint8_t> keep_;  // per component: painted into blob_mask_
  cv::Mat close_kernel_, raw_fg_, held_fg_, open_scratch_;
  std::vector<HoldRegion> held_;
  std::vector<cv::Rect> held_boxes_;  // held_ in this frame's working pixels, clipped
  cv::Mat ghost_mask_, ghost_patch_;
  std::vector<std::uint8_t> ghost_keep_;  // per component: a ghost this frame
  int ghosts_absorbed_ = 0;
  std::vector<Detection> detections_;
  EgoBackground* ego_ = nullptr;  // background_ when it is ours (stage profile, ghosts)
  DetectorStageCpu stage_cpu_;
};

}  // namespace ptz::tracking
