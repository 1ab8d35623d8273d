// Finds the selected target in the slave image near the boresight and reports its angular offset
// from the slave boresight with a confidence.
//
// Method: a template cut from the master image (pixels and blob mask around the detection) is
// scaled by the focal-length ratio slave / master. (1) Coarse search: masked normalised
// cross-correlation at the master's resolution (the slave window is shrunk instead of the template
// grown) over a window around the expected pixel. (2) Fine search: correlation of the full-size
// template at slave resolution within a few pixels, with a parabolic sub-pixel peak. (3) Silhouette
// refinement: around the aligned mask, pixels are classified target / background by the grey-level
// statistics of the mask's core and of a ring outside it; the reported pixel is the centroid of the
// target class (or, when the template carries the master's background estimate, of the pixels that
// differ from that background scaled into the slave image). The slave image is sharper than the scaled master template, so (3) removes the
// master's centroid error (x focal ratio) that (1)-(2) alone would keep.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "core/camera.hpp"

namespace ptz::tracking {

struct TargetTemplate {
  cv::Mat patch;  // CV_8UC1 master grey pixels around the target
  cv::Mat mask;   // CV_8UC1, 255 on the target's pixels, patch size
  cv::Mat background;  // CV_8UC1 master background estimate at the patch, or empty
  double master_focal_px = 0.0;  // full-resolution focal length of the master
  // Sides on which the target runs out of the master image (the patch shows only part of it):
  // bit 0 left, 1 right, 2 top, 3 bottom. The slave sees the whole target: its silhouette may
  // extend beyond the master mask on those sides.
  int truncated_sides = 0;
};

// Cuts a template around `box_px` (full-resolution master pixels) with `margin_fraction` of the box
// on every side. `mask_full` is the full-resolution foreground mask (CV_8UC1, 255 = target).
// Returns an empty template when the box does not intersect the image.
// `background_full` (optional, may be empty) is the master background model's estimate at full
// resolution; with it the silhouette step classifies slave pixels against the predicted background
// (robust to background structure of the target's own grey level).
TargetTemplate make_target_template(const cv::Mat& master_gray, const cv::Mat& mask_full,
                                    const cv::Rect2d& box_px, double master_focal_px,
                                    const cv::Mat& background_full = cv::Mat(),
                                    double margin_fraction = 0.5);

struct SlaveLocatorOptions {
  int search_radius_px = 160;     // slave pixels around the expected position
  int fine_radius_px = 6;         // slave pixels around the coarse peak
  double min_confidence = 0.4;    // below this NCC peak the result is kLowConfidence
  int max_template_px = 160;      // larger scaled templates are correlated at a coarser level
  bool refine_silhouette = true;
  double silhouette_margin = 0.15;  // of the template size: core erosion and ring width
  void check() const;
};

enum class LocateStatus { kOk, kLowConfidence, kNoTemplate, kTemplateTooLarge, kOutsideImage };  // kTemplateTooLarge: larger than the slave image
const char* to_string(LocateStatus status);

struct SlaveLocation {
  LocateStatus status = LocateStatus::kNoTemplate;
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();  // slave pixel of the target centre
  // Angular offset from the slave boresight (camera +z): rotation about camera y (x right,
  // positive = target right of the boresight) and about camera x (positive = target below).
  double offset_x_rad = 0.0, offset_y_rad = 0.0;
  Eigen::Vector3d dir_in_slave_camera = Eigen::Vector3d::UnitZ();
  double confidence = 0.0;  // NCC peak in [0, 1]
  // The target's silhouette in the slave image (255 = target) inside `silhouette_rect`; when the
  // silhouette step did not run or was rejected, the aligned scaled master mask.
  cv::Rect silhouette_rect;
  cv::Mat silhouette;
  bool ok() const { return status == LocateStatus::kOk; }
};

// Cross-view correspondence: the slave's view of the located target shrunk to the master's
// resolution, to find the master pixel of the very point the slave located (the slave ray and the
// master ray then meet at one physical point, whatever the master's own blob centroid says).
// Copies what it needs: the slave frame may be reused after make_slave_view returns.
struct SlaveView {
  cv::Mat patch;    // CV_32F slave pixels around the silhouette, at master resolution
  cv::Mat weights;  // CV_32F in [0, 1]: silhouette plus a ring of `ring_master_px`, same size
  Eigen::Vector2d located_in_patch = Eigen::Vector2d::Zero();  // the located point, patch pixels
  bool ok() const { return !patch.empty(); }
};

struct CrossViewOptions {
  double ring_master_px = 1.0;    // background ring kept around the silhouette (edge information)
  double search_radius_px = 8.0;  // master pixels around the expected master pixel
  double min_score = 0.7;         // masked NCC peak below this: no match
  void check() const;
};

// `master_focal_px`: full-resolution master focal length. Empty view when the location has no
// silhouette or the view would be smaller than 3x3 master pixels.
SlaveView make_slave_view(const cv::Mat& slave_gray, const core::CameraModel& slave_camera,
                          const SlaveLocation& location, double master_focal_px,
                          const CrossViewOptions& options);

struct CrossViewMatch {
  bool ok = false;
  Eigen::Vector2d master_px = Eigen::Vector2d::Zero();  // master pixel of the slave's located point
  double score = 0.0;                                   // masked NCC peak
};

// Masked normalised cross-correlation of the view around `expected_master_px` (the track's
// prediction at the master exposure), parabolic sub-pixel peak. Not ok when the peak is below
// min_score or on the search window's border (the true peak is outside it).
CrossViewMatch match_slave_view(const SlaveView& view, const cv::Mat& master_gray,
                                const Eigen::Vector2d& expected_master_px,
                                const CrossViewOptions& options);

class SlaveLocator {
 public:
  explicit SlaveLocator(const SlaveLocatorOptions& options);
  // `expected_px`: where the target should be in the slave image (the boresight's pixel when the
  // pointing is right). Never throws for valid images.
  SlaveLocation locate(const cv::Mat& slave_gray, const core::CameraModel& slave_camera,
                       const TargetTemplate& target, const Eigen::Vector2d& expected_px) const;

 private:
  SlaveLocatorOptions options_;
};

}  // namespace ptz::tracking
