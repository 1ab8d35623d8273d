#include "tracking/slave_locator.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#include <vector>

namespace ptz::tracking {

namespace {
void require(bool ok, const char* what) {
  if (!ok) throw std::invalid_argument(what);
}
constexpr int kMinTemplatePx = 4;           // master template side below which matching is blind
constexpr double kMinClassSeparation = 1.0;  // |mean_t - mean_b| in units of the larger sigma
constexpr double kMinDiffContrast = 1.5;     // core / ring mean background difference
constexpr double kBackgroundDiffFraction = 0.25;  // of the core-ring difference: 'differs'
constexpr double kSigmaFloorDn = 1.0;
// Accepted silhouette area relative to the scaled master mask. The mask, in whole working pixels,
// overstates a small target: an 18x13 px target cut by the border had 0.35 of its area.
constexpr double kMinAreaRatio = 0.3, kMaxAreaRatio = 2.5;
constexpr int kSilhouetteIterations = 5;
// A detection box this close to the master image border is taken as cut by it: a blob touching
// the border has its box edge at -0.5 px. (6 px while the still master's masks came back a
// working pixel off: a whole target 6 px from the border was then taken as cut.)
constexpr double kBorderTolerancePx = 1.0;
enum : int { kLeft = 1, kRight = 2, kTop = 4, kBottom = 8 };
constexpr double kSilhouetteConvergedPx = 0.05;

// Sub-pixel offset of a peak from three samples (parabola through them), in [-0.5, 0.5].
double parabola_offset(double left, double centre, double right) {
  const double denom = left - 2.0 * centre + right;
  if (std::abs(denom) < 1e-12) return 0.0;
  return std::clamp(0.5 * (left - right) / denom, -0.5, 0.5);
}

cv::Rect clip(const cv::Rect& r, cv::Size size) { return r & cv::Rect(0, 0, size.width, size.height); }
}  // namespace

const char* to_string(LocateStatus status) {
  switch (status) {
    case LocateStatus::kOk: return "ok";
    case LocateStatus::kLowConfidence: return "low_confidence";
    case LocateStatus::kNoTemplate: return "no_template";
    case LocateStatus::kTemplateTooLarge: return "template_too_large";
    case LocateStatus::kOutsideImage: return "outside_image";
  }
  return "unknown";
}

void SlaveLocatorOptions::check() const {
  require(search_radius_px >= 1, "slave_locator.search_radius_px must be >= 1");
  require(fine_radius_px >= 1, "slave_locator.fine_radius_px must be >= 1");
  require(min_confidence >= 0.0 && min_confidence <= 1.0,
          "slave_locator.min_confidence must be in [0, 1]");
  require(max_template_px >= 8, "slave_locator.max_template_px must be >= 8");
  require(silhouette_margin > 0.0 && silhouette_margin < 0.5,
          "slave_locator.silhouette_margin must be in (0, 0.5)");
}

TargetTemplate make_target_template(const cv::Mat& master_gray, const cv::Mat& mask_full,
                                    const cv::Rect2d& box, double master_focal_px,
                                    const cv::Mat& background_full, double margin_fraction) {
  TargetTemplate t;
  const double mx = box.width * margin_fraction, my = box.height * margin_fraction;
  const cv::Rect r = clip(cv::Rect(static_cast<int>(std::floor(box.x - mx)),
                                   static_cast<int>(std::floor(box.y - my)),
                                   static_cast<int>(std::ceil(box.width + 2 * mx)) + 1,
                                   static_cast<int>(std::ceil(box.height + 2 * my)) + 1),
                          master_gray.size());
  if (r.width < kMinTemplatePx || r.height < kMinTemplatePx) return t;
  t.patch = master_gray(r).clone();
  t.mask = mask_full(r).clone();
  if (!background_full.empty() && background_full.size() == master_gray.size()) {
    t.background = background_full(r).clone();
  }
  t.master_focal_px = master_focal_px;
  if (box.x <= kBorderTolerancePx) t.truncated_sides |= kLeft;
  if (box.x + box.width >= master_gray.cols - 1 - kBorderTolerancePx) t.truncated_sides |= kRight;
  if (box.y <= kBorderTolerancePx) t.truncated_sides |= kTop;
  if (box.y + box.height >= master_gray.rows - 1 - kBorderTolerancePx) t.truncated_sides |= kBottom;
  return t;
}

SlaveLocator::SlaveLocator(const SlaveLocatorOptions& options) : options_(options) {
  options_.check();
}

SlaveLocation SlaveLocator::locate(const cv::Mat& slave, const core::CameraModel& camera,
                                   const TargetTemplate& target,
                                   const Eigen::Vector2d& expected_px) const {
  SlaveLocation out;
  if (target.patch.empty() || target.master_focal_px <= 0.0 || slave.empty() ||
      slave.type() != CV_8UC1 || cv::countNonZero(target.mask) == 0) {
    return out;
  }
  const double slave_f = 0.5 * (camera.pinhole().fx + camera.pinhole().fy);
  const double ratio = slave_f / target.master_focal_px;
  // Full-size scaled mask (for the silhouette step) and, when the scaled template is larger than
  // max_template_px, a pyramid level q at which the correlation runs instead.
  const cv::Size ts(static_cast<int>(std::lround(target.patch.cols * ratio)),
                    static_cast<int>(std::lround(target.patch.rows * ratio)));
  if (ts.width > slave.cols || ts.height > slave.rows) {
    out.status = LocateStatus::kTemplateTooLarge;
    return out;
  }
  // The master mask may miss parts of the target (low-contrast stripes): use its convex hull.
  cv::Mat tmask;
  {
    cv::Mat hull_mask = cv::Mat::zeros(target.mask.size(), CV_8UC1);
    std::vector<cv::Point> pts, hull;
    cv::findNonZero(target.mask, pts);
    cv::convexHull(pts, hull);
    cv::fillConvexPoly(hull_mask, hull, cv::Scalar(255));
    cv::resize(hull_mask, tmask, ts, 0, 0, cv::INTER_NEAREST);
  }
  const int q = std::max(1, static_cast<int>(std::ceil(static_cast<double>(std::max(ts.width, ts.height)) /
                                                       options_.max_template_px)));
  cv::Mat level;
  if (q > 1) {
    cv::resize(slave, level, cv::Size(slave.cols / q, slave.rows / q), 0, 0, cv::INTER_AREA);
  } else {
    level = slave;
  }
  const double lratio = ratio / q;
  const cv::Size lts(std::max(1, static_cast<int>(std::lround(target.patch.cols * lratio))),
                     std::max(1, static_cast<int>(std::lround(target.patch.rows * lratio))));
  cv::Mat tpl;
  cv::resize(target.patch, tpl, lts, 0, 0, lratio >= 1.0 ? cv::INTER_CUBIC : cv::INTER_AREA);
  const Eigen::Vector2d expected_l = (expected_px.array() + 0.5) / q - 0.5;

  // (1) Coarse: the level's window shrunk to the master's resolution.
  const int r = std::max(1, options_.search_radius_px / q);
  const cv::Rect window = clip(cv::Rect(static_cast<int>(std::lround(expected_l.x())) - r - lts.width / 2,
                                        static_cast<int>(std::lround(expected_l.y())) - r - lts.height / 2,
                                        2 * r + lts.width, 2 * r + lts.height),
                               level.size());
  if (window.width < lts.width || window.height < lts.height) {
    out.status = LocateStatus::kOutsideImage;
    return out;
  }
  double coarse_x = 0.0, coarse_y = 0.0;  // template top-left in the level
  if (lratio > 1.5) {
    cv::Mat small;
    cv::resize(level(window), small,
               cv::Size(std::max(target.patch.cols, static_cast<int>(window.width / lratio)),
                        std::max(target.patch.rows, static_cast<int>(window.height / lratio))),
               0, 0, cv::INTER_AREA);
    cv::Mat score;
    cv::matchTemplate(small, target.patch, score, cv::TM_CCOEFF_NORMED);
    cv::Point peak;
    cv::minMaxLoc(score, nullptr, nullptr, nullptr, &peak);
    const double sx = static_cast<double>(window.width) / small.cols;
    const double sy = static_cast<double>(window.height) / small.rows;
    coarse_x = window.x + peak.x * sx;
    coarse_y = window.y + peak.y * sy;
  } else {
    coarse_x = window.x + 0.5 * (window.width - lts.width);
    coarse_y = window.y + 0.5 * (window.height - lts.height);
  }

  // (2) Fine: full-size template at the level's resolution.
  const int fr = lratio > 1.5 ? options_.fine_radius_px + static_cast<int>(std::ceil(lratio)) : r;
  const cv::Rect fine = clip(cv::Rect(static_cast<int>(std::lround(coarse_x)) - fr,
                                      static_cast<int>(std::lround(coarse_y)) - fr,
                                      lts.width + 2 * fr, lts.height + 2 * fr),
                             level.size());
  if (fine.width < lts.width + 2 || fine.height < lts.height + 2) {
    out.status = LocateStatus::kOutsideImage;
    return out;
  }
  cv::Mat score;
  cv::matchTemplate(level(fine), tpl, score, cv::TM_CCOEFF_NORMED);
  double best = 0.0;
  cv::Point peak;
  cv::minMaxLoc(score, nullptr, &best, nullptr, &peak);
  double dx = 0.0, dy = 0.0;
  if (peak.x > 0 && peak.x < score.cols - 1) {
    dx = parabola_offset(score.at<float>(peak.y, peak.x - 1), best,
                         score.at<float>(peak.y, peak.x + 1));
  }
  if (peak.y > 0 && peak.y < score.rows - 1) {
    dy = parabola_offset(score.at<float>(peak.y - 1, peak.x), best,
                         score.at<float>(peak.y + 1, peak.x));
  }
  // Template top-left back at slave resolution.
  const double tl_x = (fine.x + peak.x + dx + 0.5) * q - 0.5;
  const double tl_y = (fine.y + peak.y + dy + 0.5) * q - 0.5;
  const cv::Moments mm = cv::moments(tmask, true);
  Eigen::Vector2d centre(tl_x + mm.m10 / mm.m00, tl_y + mm.m01 / mm.m00);

  // (3) Silhouette refinement in the slave image.
  // Iterated: the prior is re-placed at the new centre, so an offset of the master mask (its
  // centroid error x focal ratio) does not survive.
  const int margin = std::max(1, static_cast<int>(std::lround(
                                     options_.silhouette_margin * std::min(ts.width, ts.height))));
  // Predicted slave background: the master's background estimate scaled by the focal ratio and
  // placed where the template matched.
  cv::Mat bg_diff;
  cv::Rect bg_rect;
  if (options_.refine_silhouette && !target.background.empty()) {
    bg_rect = cv::Rect(static_cast<int>(std::lround(tl_x)), static_cast<int>(std::lround(tl_y)),
                       ts.width, ts.height) & cv::Rect(0, 0, slave.cols, slave.rows);
    if (bg_rect.area() > 0) {
      cv::Mat bg_scaled;
      cv::resize(target.background, bg_scaled, ts, 0, 0, cv::INTER_CUBIC);
      const cv::Rect src(bg_rect.x - static_cast<int>(std::lround(tl_x)),
                         bg_rect.y - static_cast<int>(std::lround(tl_y)), bg_rect.width,
                         bg_rect.height);
      cv::absdiff(slave(bg_rect), bg_scaled(src), bg_diff);
    }
  }
  for (int iter = 0; options_.refine_silhouette && iter < kSilhouetteIterations; ++iter) {
    const Eigen::Vector2d previous = centre;
    const int ox = static_cast<int>(std::lround(centre.x() - mm.m10 / mm.m00));
    const int oy = static_cast<int>(std::lround(centre.y() - mm.m01 / mm.m00));
    // A target cut by the master image border may continue on that side by up to the patch size.
    const int el = (target.truncated_sides & kLeft) ? ts.width : 0;
    const int er = (target.truncated_sides & kRight) ? ts.width : 0;
    const int et = (target.truncated_sides & kTop) ? ts.height : 0;
    const int eb = (target.truncated_sides & kBottom) ? ts.height : 0;
    const cv::Rect region_full(ox - 2 * margin - el, oy - 2 * margin - et,
                               ts.width + 4 * margin + el + er, ts.height + 4 * margin + et + eb);
    // Near the image border only the part inside the image is used.
    const cv::Rect region = region_full & cv::Rect(0, 0, slave.cols, slave.rows);
    if (region.area() > 0) {
      cv::Mat prior_full = cv::Mat::zeros(region_full.size(), CV_8UC1);
      tmask.copyTo(prior_full(cv::Rect(2 * margin + el, 2 * margin + et, ts.width, ts.height)));
      const cv::Mat visible_full = prior_full.clone();  // the part the master saw
      // One-sided dilations carry the prior out to the cut sides.
      if (el > 0) cv::dilate(prior_full, prior_full, cv::Mat::ones(1, el + 1, CV_8UC1), cv::Point(0, 0));
      if (er > 0) cv::dilate(prior_full, prior_full, cv::Mat::ones(1, er + 1, CV_8UC1), cv::Point(er, 0));
      if (et > 0) cv::dilate(prior_full, prior_full, cv::Mat::ones(et + 1, 1, CV_8UC1), cv::Point(0, 0));
      if (eb > 0) cv::dilate(prior_full, prior_full, cv::Mat::ones(eb + 1, 1, CV_8UC1), cv::Point(0, eb));
      const cv::Mat prior = prior_full(region - region_full.tl());
      const cv::Mat k1 = cv::getStructuringElement(cv::MORPH_ELLIPSE, {2 * margin + 1, 2 * margin + 1});
      const cv::Mat k2 = cv::getStructuringElement(cv::MORPH_ELLIPSE, {4 * margin + 1, 4 * margin + 1});
      cv::Mat core_mask, near, far;
      cv::erode(visible_full(region - region_full.tl()), core_mask, k1);
      cv::dilate(prior, near, k1);
      cv::dilate(prior, far, k2);
      const cv::Mat ring = far & ~near;
      const cv::Mat patch = slave(region);
      cv::Mat cls = cv::Mat::zeros(region.size(), CV_8UC1);
      bool classified = false;
      if (cv::countNonZero(core_mask) > 0 && cv::countNonZero(ring) > 0) {
        cv::Scalar mt, st, mb, sb;
        cv::meanStdDev(patch, mt, st, core_mask);
        cv::meanStdDev(patch, mb, sb, ring);
        const double s_t = std::max(st[0], kSigmaFloorDn), s_b = std::max(sb[0], kSigmaFloorDn);
        if (std::abs(mt[0] - mb[0]) > kMinClassSeparation * std::max(s_t, s_b)) {
          for (int y = 0; y < region.height; ++y) {
            const uint8_t* p = patch.ptr<uint8_t>(y);
            const uint8_t* f = far.ptr<uint8_t>(y);
            uint8_t* c = cls.ptr<uint8_t>(y);
            for (int x = 0; x < region.width; ++x) {
              if (!f[x]) continue;
              const double zt = (p[x] - mt[0]) / s_t, zb = (p[x] - mb[0]) / s_b;
              // Gaussian log-likelihood ratio, equal priors.
              if (zt * zt + 2.0 * std::log(s_t) < zb * zb + 2.0 * std::log(s_b)) c[x] = 255;
            }
          }
          classified = true;
        }
      }
      if (classified && !bg_diff.empty()) {
        // Exclude pixels that equal the master's background scaled into the slave image
        // (background structure of the target's own grey level).
        cv::Mat diff = cv::Mat::zeros(region.size(), CV_8UC1);
        const cv::Rect common = region & bg_rect;
        cv::Mat known = cv::Mat::zeros(region.size(), CV_8UC1);
        if (common.area() > 0) {
          bg_diff(common - bg_rect.tl()).copyTo(diff(common - region.tl()));
          known(common - region.tl()).setTo(255);
        }
        const double in_core = cv::mean(diff, core_mask)[0];
        const double in_ring = cv::mean(diff, ring)[0];
        if (in_core > kMinDiffContrast * in_ring) {
          cv::Mat differs;
          cv::compare(diff, in_ring + kBackgroundDiffFraction * (in_core - in_ring), differs,
                      cv::CMP_GT);
          cv::dilate(differs, differs, cv::Mat());
          differs |= ~known;  // no background prediction there (beyond the master's patch)
          cls &= differs;
        }
      }
      {
        if (classified) {
          // Background structure of the target's grey level next to it must not pull the
          // centroid: keep only pixels near the aligned prior (the difference against the
          // predicted background already excludes it, so there the wider zone is kept).
          cls &= near;
          cv::morphologyEx(cls, cls, cv::MORPH_OPEN, cv::Mat());
          cv::Mat cc, stats, cents;
          const int n = cv::connectedComponentsWithStats(cls, cc, stats, cents, 8, CV_32S);
          int best_label = -1, best_area = 0;
          for (int i = 1; i < n; ++i) {
            const int area = stats.at<int>(i, cv::CC_STAT_AREA);
            if (area > best_area) {
              best_area = area;
              best_label = i;
            }
          }
          const double prior_area = cv::countNonZero(prior);
          const double mask_area = std::min(prior_area, static_cast<double>(cv::countNonZero(tmask)));
          if (best_label > 0 && best_area > kMinAreaRatio * mask_area &&
              best_area < kMaxAreaRatio * prior_area) {
            centre = Eigen::Vector2d(region.x + cents.at<double>(best_label, 0),
                                     region.y + cents.at<double>(best_label, 1));
            cv::compare(cc, best_label, out.silhouette, cv::CMP_EQ);
            out.silhouette_rect = region;
          }
        }
      }
    }
    // A cut target: the prior stays where the visible part matched (re-centring it on the whole
    // target's centroid would walk the one-sided extension away).
    if (target.truncated_sides != 0) break;
    if ((centre - previous).norm() < kSilhouetteConvergedPx) break;
  }

  if (out.silhouette.empty()) {
    // No silhouette: the aligned scaled master mask (inside the image).
    const cv::Rect placed(static_cast<int>(std::lround(centre.x() - mm.m10 / mm.m00)),
                          static_cast<int>(std::lround(centre.y() - mm.m01 / mm.m00)), ts.width,
                          ts.height);
    const cv::Rect inside = placed & cv::Rect(0, 0, slave.cols, slave.rows);
    if (inside.area() > 0) {
      out.silhouette = tmask(inside - placed.tl()).clone();
      out.silhouette_rect = inside;
    }
  }
  out.pixel = centre;
  out.confidence = std::clamp(best, 0.0, 1.0);
  const auto ray = camera.unproject(centre);
  if (!ray.ok()) {
    out.status = LocateStatus::kOutsideImage;
    return out;
  }
  out.dir_in_slave_camera = ray.dir_in_camera;
  out.offset_x_rad = std::atan2(ray.dir_in_camera.x(), ray.dir_in_camera.z());
  out.offset_y_rad = std::atan2(ray.dir_in_camera.y(), ray.dir_in_camera.z());
  out.status = out.confidence >= options_.min_confidence ? LocateStatus::kOk
                                                         : LocateStatus::kLowConfidence;
  return out;
}

}  // namespace ptz::tracking

namespace ptz::tracking {

void CrossViewOptions::check() const {
  require(ring_master_px >= 0.0, "cross_view.ring_master_px must be >= 0");
  require(search_radius_px >= 1.0, "cross_view.search_radius_px must be >= 1");
  require(min_score >= 0.0 && min_score <= 1.0, "cross_view.min_score must be in [0, 1]");
}

SlaveView make_slave_view(const cv::Mat& slave, const core::CameraModel& camera,
                          const SlaveLocation& loc, double master_focal_px,
                          const CrossViewOptions& options) {
  SlaveView view;
  if (loc.silhouette.empty() || master_focal_px <= 0.0 || slave.empty()) return view;
  const double ratio = 0.5 * (camera.pinhole().fx + camera.pinhole().fy) / master_focal_px;
  if (!(ratio > 0.0)) return view;
  std::vector<cv::Point> pts;
  cv::findNonZero(loc.silhouette, pts);
  if (pts.empty()) return view;
  const cv::Rect sil = cv::boundingRect(pts) + loc.silhouette_rect.tl();
  // Patch: silhouette box plus the ring plus one master pixel, a whole number of master pixels.
  const double pad_master = options.ring_master_px + 1.0;
  const int tw = static_cast<int>(std::ceil(sil.width / ratio + 2.0 * pad_master));
  const int th = static_cast<int>(std::ceil(sil.height / ratio + 2.0 * pad_master));
  if (tw < 3 || th < 3) return view;
  const int rw = static_cast<int>(std::lround(tw * ratio)), rh = static_cast<int>(std::lround(th * ratio));
  const cv::Point2d c(sil.x + 0.5 * (sil.width - 1), sil.y + 0.5 * (sil.height - 1));
  const cv::Rect roi(static_cast<int>(std::lround(c.x - 0.5 * (rw - 1))),
                     static_cast<int>(std::lround(c.y - 0.5 * (rh - 1))), rw, rh);
  if ((roi & cv::Rect(0, 0, slave.cols, slave.rows)) != roi) return view;  // not whole in the image
  // Weights: silhouette dilated by the ring, area-averaged to master pixels.
  cv::Mat mask = cv::Mat::zeros(roi.size(), CV_8UC1);
  const cv::Rect sil_in_roi = loc.silhouette_rect - roi.tl();
  const cv::Rect common = sil_in_roi & cv::Rect(0, 0, roi.width, roi.height);
  if (common.area() == 0) return view;
  loc.silhouette(common - sil_in_roi.tl()).copyTo(mask(common));
  const int ring = static_cast<int>(std::lround(options.ring_master_px * ratio));
  if (ring > 0) {
    cv::dilate(mask, mask,
               cv::getStructuringElement(cv::MORPH_ELLIPSE, {2 * ring + 1, 2 * ring + 1}));
  }
  cv::Mat patch, weights;
  cv::resize(slave(roi), patch, cv::Size(tw, th), 0, 0, cv::INTER_AREA);
  cv::resize(mask, weights, cv::Size(tw, th), 0, 0, cv::INTER_AREA);
  patch.convertTo(view.patch, CV_32F);
  weights.convertTo(view.weights, CV_32F, 1.0 / 255.0);
  const double sx = static_cast<double>(tw) / rw, sy = static_cast<double>(th) / rh;
  view.located_in_patch = {(loc.pixel.x() - roi.x + 0.5) * sx - 0.5,
                           (loc.pixel.y() - roi.y + 0.5) * sy - 0.5};
  return view;
}

CrossViewMatch match_slave_view(const SlaveView& view, const cv::Mat& master,
                                const Eigen::Vector2d& expected_px, const CrossViewOptions& options) {
  CrossViewMatch out;
  if (!view.ok() || master.empty() || master.type() != CV_8UC1) return out;
  // Search window for the patch's top-left corner.
  const int r = static_cast<int>(std::ceil(options.search_radius_px));
  const Eigen::Vector2d tl = expected_px - view.located_in_patch;
  const cv::Rect window(static_cast<int>(std::lround(tl.x())) - r, static_cast<int>(std::lround(tl.y())) - r,
                        view.patch.cols + 2 * r, view.patch.rows + 2 * r);
  if ((window & cv::Rect(0, 0, master.cols, master.rows)) != window) return out;
  cv::Mat image;
  master(window).convertTo(image, CV_32F);
  cv::Mat score;
  cv::matchTemplate(image, view.patch, score, cv::TM_CCOEFF_NORMED, view.weights);
  cv::patchNaNs(score, -1.0);
  double best = 0.0;
  cv::Point peak;
  cv::minMaxLoc(score, nullptr, &best, nullptr, &peak);
  out.score = best;
  if (best < options.min_score || peak.x == 0 || peak.y == 0 || peak.x == score.cols - 1 ||
      peak.y == score.rows - 1) {
    return out;
  }
  const double dx = parabola_offset(score.at<float>(peak.y, peak.x - 1), best,
                                    score.at<float>(peak.y, peak.x + 1));
  const double dy = parabola_offset(score.at<float>(peak.y - 1, peak.x), best,
                                    score.at<float>(peak.y + 1, peak.x));
  out.master_px = Eigen::Vector2d(window.x + peak.x + dx, window.y + peak.y + dy) + view.located_in_patch;
  out.ok = true;
  return out;
}

}  // namespace ptz::tracking
