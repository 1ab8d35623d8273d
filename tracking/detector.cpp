#include "tracking/detector.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

#include "tracking/ego_background.hpp"

namespace ptz::tracking {

namespace {
void require(bool ok, const char* what) {
  if (!ok) throw std::invalid_argument(what);
}
constexpr double kCentroidSigmaWorkingPx = 0.5;  // blob centroid noise, working px

// Opening by a side x side square (none for side <= 1). Erodes with the square's top-left at the
// pixel and dilates with its bottom-right: no shift for an even side, which OpenCV's shared anchor
// gives it.
void open_square(const cv::Mat& in, int side, cv::Mat* scratch, cv::Mat* out) {
  if (side <= 1) {
    in.copyTo(*out);
    return;
  }
  const cv::Mat square = cv::Mat::ones(side, side, CV_8U);
  cv::erode(in, *scratch, square, {0, 0});
  cv::dilate(*scratch, *out, square, {side - 1, side - 1});
}
}  // namespace

void DetectorOptions::check() const {
  require(scale > 0.0 && scale <= 1.0, "detector.scale must be in (0, 1]");
  require(open_size_px >= 0 && open_size_px <= 17, "detector.open_size_px must be in [0, 17]");
  require(held_open_size_px >= 0 && held_open_size_px <= 17,
          "detector.held_open_size_px must be in [0, 17]");
  require(close_radius_px >= 0 && close_radius_px <= 8,
          "detector.close_radius_px must be in [0, 8]");
  require(target_size_min_m > 0.0 && target_size_max_m >= target_size_min_m,
          "detector.target_size_min_m must be > 0 and <= target_size_max_m");
  require(range_min_m > 0.0 && range_max_m >= range_min_m,
          "detector.range_min_m must be > 0 and <= range_max_m");
  require(min_fill > 0.0 && min_fill <= 1.0, "detector.min_fill must be in (0, 1]");
  require(min_blob_area_px >= 1, "detector.min_blob_area_px must be >= 1");
  require(max_detections >= 1, "detector.max_detections must be >= 1");
  require(ghost_edge_ratio >= 0.0 && ghost_edge_ratio <= 1.0,
          "detector.ghost_edge_ratio must be in [0, 1]");
  require(ghost_min_edge_dn >= 0.0 && std::isfinite(ghost_min_edge_dn),
          "detector.ghost_min_edge_dn must be finite and >= 0");
  require(ghost_outline_fraction > 0.0 && ghost_outline_fraction <= 1.0,
          "detector.ghost_outline_fraction must be in (0, 1]");
  ours.check();
  opencv.check();
}

Detector::Detector(const core::CameraModel& camera, cv::Size full_size, PixelFormat format,
                   const DetectorOptions& options)
    : options_(options), format_(format), full_size_(full_size) {
  options_.check();
  if (full_size.width != camera.width() || full_size.height != camera.height()) {
    throw std::invalid_argument("Detector: frame size differs from the camera model's size");
  }
  // Effective scale and working size as to_working_gray will produce them.
  cv::Mat probe(full_size, CV_8UC1, cv::Scalar(0)), probe_out;
  const double eff = to_working_gray(probe, format, options_.scale, &probe_out);
  working_ = std::make_unique<WorkingCamera>(camera, eff, probe_out.size());
  if (options_.method == BackgroundMethod::kOurs) {
    auto ego = std::make_unique<EgoBackground>(*working_, options_.ours);
    ego->set_measure_stage_cpu(options_.measure_stage_cpu);
    ego_ = ego.get();
    background_ = std::move(ego);
  } else {
    background_ = make_opencv_background(options_.method, options_.opencv);
  }
  const double f = working_->focal_px();
  const double smallest = options_.target_size_min_m / options_.range_max_m * f;
  const double largest = options_.target_size_max_m / options_.range_min_m * f;
  min_area_ = std::max<double>(options_.min_blob_area_px, smallest * smallest * options_.min_fill);
  max_area_ = std::max(min_area_, largest * largest);
  if (options_.close_radius_px > 0) {
    const int k = 2 * options_.close_radius_px + 1;
    close_kernel_ = cv::getStructuringElement(cv::MORPH_ELLIPSE, {k, k});
  }
}

bool Detector::background_full(cv::Mat* out) const {
  cv::Mat working;
  if (!background_->background_image(&working) || working.empty()) return false;
  cv::resize(working, *out, full_size_, 0, 0, cv::INTER_LINEAR);
  return true;
}

const std::vector<Detection>& Detector::process(const MasterFrame& frame) {
  detections_.clear();
  if (frame.image.size() != full_size_ || frame.image.type() != CV_8UC1) return detections_;
  const bool measure = options_.measure_stage_cpu;
  CpuLaps laps(measure);
  to_working_gray(frame.image, format_, options_.scale, &gray_);
  laps.lap(&stage_cpu_.input_ns);
  background_->apply(gray_, frame.world_from_camera, &raw_labels_);
  if (measure) {
    const std::int64_t input_ns = stage_cpu_.input_ns;
    std::int64_t background_ns = 0;
    laps.lap(&background_ns);
    if (ego_ != nullptr) {
      stage_cpu_ = ego_->stage_cpu();
    } else {
      stage_cpu_ = DetectorStageCpu{};
      stage_cpu_.model_ns = background_ns;
    }
    stage_cpu_.input_ns = input_ns;
  }

  cv::compare(raw_labels_, kLabelForeground, raw_fg_, cv::CMP_EQ);
  open_square(raw_fg_, options_.open_size_px, &open_scratch_, &fg_);
  // The held regions (tracked targets) in this frame's working pixels, one pixel of slack.
  held_boxes_.clear();
  const cv::Rect image(0, 0, raw_fg_.cols, raw_fg_.rows);
  const double f = working_->focal_px();
  for (const HoldRegion& r : held_) {
    const auto c = working_->project(frame.world_from_camera.transpose() * r.dir_in_world);
    if (!c) continue;
    const double hw = r.half_width_rad * f + 1.0, hh = r.half_height_rad * f + 1.0;
    if (!hold_box_in_range(*c, hw, hh, raw_fg_.size())) continue;
    const cv::Rect box = cv::Rect(static_cast<int>(std::floor(c->x() - hw)),
                                  static_cast<int>(std::floor(c->y() - hh)),
                                  static_cast<int>(std::ceil(2.0 * hw)) + 1,
                                  static_cast<int>(std::ceil(2.0 * hh)) + 1) &
                         image;
    if (box.area() > 0) held_boxes_.push_back(box);
  }
  if (options_.held_open_size_px < options_.open_size_px) {
    // A held region that the opening emptied gets the smaller square's pixels: a target two
    // pixels high stays. Where something is left, nothing is added (more fragments of a faint
    // target are more false tracks).
    const int margin = std::max(options_.held_open_size_px - 1, 0);
    for (const cv::Rect& box : held_boxes_) {
      if (cv::countNonZero(fg_(box)) > 0) continue;
      // The opening of the box alone, from the raw mask around it (a square reaches `margin`).
      const cv::Rect around = cv::Rect(box.x - margin, box.y - margin, box.width + 2 * margin,
                                       box.height + 2 * margin) &
                              image;
      open_square(raw_fg_(around), options_.held_open_size_px, &open_scratch_, &held_fg_);
      held_fg_(box - around.tl()).copyTo(fg_(box));
    }
  }
  if (!close_kernel_.empty()) cv::morphologyEx(fg_, fg_, cv::MORPH_CLOSE, close_kernel_);
  laps.lap(&stage_cpu_.cleanup_ns);

  components_.compute(fg_);
  const std::vector<ComponentStats>& blobs = components_.components();
  blob_mask_.create(fg_.size(), CV_8UC1);
  blob_mask_.setTo(0);
  const double s = working_->scale();
  accepted_.clear();
  for (int i = 0; i < static_cast<int>(blobs.size()); ++i) {
    const double area = blobs[static_cast<size_t>(i)].area;
    if (area < min_area_ || area > max_area_) continue;
    accepted_.push_back(i);
  }
  // Largest first; equal areas in raster order of their first pixel.
  std::stable_sort(accepted_.begin(), accepted_.end(), [&](int a, int b) {
    return blobs[static_cast<size_t>(a)].area > blobs[static_cast<size_t>(b)].area;
  });
  if (accepted_.size() > static_cast<size_t>(options_.max_detections)) {
    accepted_.resize(options_.max_detections);
  }
  keep_.assign(blobs.size(), 0);
  if (options_.ghost_edge_ratio > 0.0 && ego_ != nullptr) absorb_ghosts(blobs);
  for (int i : accepted_) {
    if (i < 0) continue;  // a ghost
    const ComponentStats& st = blobs[static_cast<size_t>(i)];
    const Eigen::Vector2d centroid_w(st.centroid_x, st.centroid_y);
    const auto ray = working_->unproject(centroid_w);
    if (!ray.ok()) continue;
    Detection d;
    d.time_ns = frame.exposure_ns;
    d.centroid_px = working_->to_full(centroid_w);
    const Eigen::Vector2d tl = working_->to_full({st.left - 0.5, st.top - 0.5});
    d.box_px = cv::Rect2d(tl.x(), tl.y(), st.width() / s, st.height() / s);
    d.area_px = st.area / (s * s);
    d.dir_in_world = frame.world_from_camera * ray.dir_in_camera;
    d.az_el = core::az_el_from_direction(d.dir_in_world);
    d.angular_width_rad = st.width() / f;
    d.angular_height_rad = st.height() / f;
    d.centroid_sigma_rad = kCentroidSigmaWorkingPx / f;
    detections_.push_back(d);
    keep_[static_cast<size_t>(i)] = 1;
  }
  components_.paint(keep_, 255, &blob_mask_);
  laps.lap(&stage_cpu_.blobs_ns);
  return detections_;
}

void Detector::absorb_ghosts(const std::vector<ComponentStats>& blobs) {
  const cv::Rect image(0, 0, fg_.cols, fg_.rows);
  bool any = false;
  cv::Rect ghosts;  // the ghosts' boxes together
  for (int& i : accepted_) {
    const ComponentStats& st = blobs[static_cast<size_t>(i)];
    const cv::Rect blob(st.left, st.top, st.width(), st.height());
    const bool held = std::any_of(held_boxes_.begin(), held_boxes_.end(),
                                  [&](const cv::Rect& b) { return (b & blob).area() > 0; });
    if (held) continue;
    // The blob's box with the neighbours its outline's gradients read.
    const cv::Rect box = cv::Rect(blob.x - 1, blob.y - 1, blob.width + 2, blob.height + 2) & image;
    if (!ego_->background_patch(box, &ghost_patch_)) break;
    const OutlineEdges e = outline_edges(fg_(box), gray_(box), ghost_patch_, blob - box.tl(),
                                         options_.ghost_edge_ratio, options_.ghost_min_edge_dn);
    if (e.pixels == 0 || e.background < options_.ghost_min_edge_dn * e.pixels) continue;
    const bool faded_outline = e.frame < options_.ghost_edge_ratio * e.background;
    const bool mostly_faded = e.ghost_pixels >= options_.ghost_outline_fraction * e.pixels;
    if (!faded_outline && !mostly_faded) continue;
    if (!any) ghost_keep_.assign(blobs.size(), 0);
    ghosts = any ? (ghosts | blob) : blob;
    any = true;
    ghost_keep_[static_cast<size_t>(i)] = 1;
    i = -1;
    ++ghosts_absorbed_;
  }
  if (!any) return;
  ghost_mask_.create(fg_.size(), CV_8UC1);
  ghost_mask_.setTo(0);
  components_.paint(ghost_keep_, 255, &ghost_mask_);
  ego_->absorb(ghost_mask_, ghosts);
}

OutlineEdges outline_edges(const cv::Mat& fg, const cv::Mat& frame, const cv::Mat& background,
                           cv::Rect box, double edge_ratio, double min_edge_dn) {
  OutlineEdges e;
  box &= cv::Rect(1, 1, fg.cols - 2, fg.rows - 2);  // every pixel has its four neighbours
  for (int y = box.y; y < box.y + box.height; ++y) {
    const uint8_t* m = fg.ptr<uint8_t>(y);
    const uint8_t* mu = fg.ptr<uint8_t>(y - 1);
    const uint8_t* md = fg.ptr<uint8_t>(y + 1);
    const uint8_t* f = frame.ptr<uint8_t>(y);
    const uint8_t* fu = frame.ptr<uint8_t>(y - 1);
    const uint8_t* fd = frame.ptr<uint8_t>(y + 1);
    const uint8_t* b = background.ptr<uint8_t>(y);
    const uint8_t* bu = background.ptr<uint8_t>(y - 1);
    const uint8_t* bd = background.ptr<uint8_t>(y + 1);
    for (int x = box.x; x < box.x + box.width; ++x) {
      if (!m[x] || (m[x - 1] && m[x + 1] && mu[x] && md[x])) continue;
      const double fe = 0.5 * (std::abs(f[x + 1] - f[x - 1]) + std::abs(fd[x] - fu[x]));
      const double be = 0.5 * (std::abs(b[x + 1] - b[x - 1]) + std::abs(bd[x] - bu[x]));
      e.frame += fe;
      e.background += be;
      ++e.pixels;
      if (be >= min_edge_dn && fe < edge_ratio * be) ++e.ghost_pixels;
    }
  }
  return e;
}

}  // namespace ptz::tracking
