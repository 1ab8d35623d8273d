#include "calibration/plot.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "calibration/session_common.hpp"

namespace ptz::calibration {
namespace {

const cv::Scalar kPalette[] = {{200, 90, 30},  {40, 40, 210}, {40, 160, 40},
                               {160, 40, 160}, {0, 140, 220}, {90, 90, 90}};

cv::Scalar colour(int i) { return kPalette[static_cast<size_t>(std::abs(i)) % 6]; }

// "Nice" tick step for a range (1, 2, 5 x 10^k).
double tick_step(double span, int target) {
  const double raw = span / std::max(1, target);
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  for (double m : {1.0, 2.0, 5.0, 10.0}) {
    if (raw <= m * mag) return m * mag;
  }
  return 10.0 * mag;
}

std::string fmt(double v, double step) {
  char buf[32];
  const int decimals = step >= 1.0 ? 0 : static_cast<int>(std::ceil(-std::log10(step)));
  std::snprintf(buf, sizeof buf, "%.*f", std::min(decimals, 6), v);
  return buf;
}

}  // namespace

void Plot::save_png(const std::string& path, int width, int height) const {
  cv::Mat img(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
  const int left = 90, right = 30, top = note.empty() ? 50 : 70, bottom = 70;
  const cv::Rect area(left, top, width - left - right, height - top - bottom);

  double x0 = x_min, x1 = x_max, y0 = y_min, y1 = y_max;
  if (!fixed_range) {
    x0 = y0 = std::numeric_limits<double>::infinity();
    x1 = y1 = -x0;
    for (const auto& s : series) {
      for (size_t i = 0; i < s.x.size(); ++i) {
        const double xe = s.dx.empty() ? s.x[i] : s.x[i] + s.dx[i] * vector_scale;
        const double ye = s.dy.empty() ? s.y[i] : s.y[i] + s.dy[i] * vector_scale;
        x0 = std::min({x0, s.x[i], xe});
        x1 = std::max({x1, s.x[i], xe});
        y0 = std::min({y0, s.y[i], ye});
        y1 = std::max({y1, s.y[i], ye});
        if (s.bars) y0 = std::min(y0, 0.0);
      }
    }
    if (!std::isfinite(x0)) x0 = 0, x1 = 1, y0 = 0, y1 = 1;
    if (x1 - x0 < 1e-12) x0 -= 0.5, x1 += 0.5;
    if (y1 - y0 < 1e-12) y0 -= 0.5, y1 += 0.5;
    const double px = 0.05 * (x1 - x0), py = 0.08 * (y1 - y0);
    x0 -= px, x1 += px;
    y1 += py;
    if (y0 < 0 || !std::any_of(series.begin(), series.end(), [](auto& s) { return s.bars; }))
      y0 -= py;
  }
  auto to_px = [&](double x, double y) {
    const double fx = (x - x0) / (x1 - x0);
    const double fy = (y - y0) / (y1 - y0);
    return cv::Point2d(area.x + fx * area.width,
                       y_down ? area.y + fy * area.height : area.y + (1 - fy) * area.height);
  };
  const int font = cv::FONT_HERSHEY_SIMPLEX;
  // Grid and ticks.
  const double sx = tick_step(x1 - x0, 8), sy = tick_step(y1 - y0, 6);
  for (double t = std::ceil(x0 / sx) * sx; t <= x1; t += sx) {
    const cv::Point2d p = to_px(t, y0);
    cv::line(img, {static_cast<int>(p.x), area.y}, {static_cast<int>(p.x), area.y + area.height},
             {225, 225, 225}, 1);
    cv::putText(img, fmt(t, sx), {static_cast<int>(p.x) - 18, area.y + area.height + 20}, font,
                0.45, {0, 0, 0}, 1, cv::LINE_AA);
  }
  for (double t = std::ceil(y0 / sy) * sy; t <= y1; t += sy) {
    const cv::Point2d p = to_px(x0, t);
    cv::line(img, {area.x, static_cast<int>(p.y)}, {area.x + area.width, static_cast<int>(p.y)},
             {225, 225, 225}, 1);
    cv::putText(img, fmt(t, sy), {8, static_cast<int>(p.y) + 5}, font, 0.45, {0, 0, 0}, 1,
                cv::LINE_AA);
  }
  cv::rectangle(img, area, {0, 0, 0}, 1);
  cv::putText(img, title, {left, 28}, font, 0.7, {0, 0, 0}, 2, cv::LINE_AA);
  if (!note.empty()) cv::putText(img, note, {left, 52}, font, 0.5, {60, 60, 60}, 1, cv::LINE_AA);
  cv::putText(img, x_label, {area.x + area.width / 2 - 80, height - 20}, font, 0.55, {0, 0, 0}, 1,
              cv::LINE_AA);
  {
    // Y label, rotated.
    int base = 0;
    const cv::Size ts = cv::getTextSize(y_label, font, 0.55, 1, &base);
    cv::Mat lab(ts.height + base + 4, ts.width + 4, CV_8UC3, cv::Scalar(255, 255, 255));
    cv::putText(lab, y_label, {2, ts.height + 1}, font, 0.55, {0, 0, 0}, 1, cv::LINE_AA);
    cv::Mat rot;
    cv::rotate(lab, rot, cv::ROTATE_90_COUNTERCLOCKWISE);
    const int yy = std::max(0, area.y + area.height / 2 - rot.rows / 2);
    if (yy + rot.rows <= img.rows && 50 + rot.cols <= img.cols)
      rot.copyTo(img(cv::Rect(50, yy, rot.cols, rot.rows)));
  }
  // Data.
  int legend_y = area.y + 18;
  for (const auto& s : series) {
    const cv::Scalar c = colour(s.colour);
    for (size_t i = 0; i < s.x.size(); ++i) {
      const cv::Point2d p = to_px(s.x[i], s.y[i]);
      if (s.bars) {
        const cv::Point2d b = to_px(s.x[i], std::max(y0, 0.0));
        const double w = std::max(2.0, 0.6 * area.width / std::max<size_t>(1, s.x.size() + 1));
        cv::rectangle(img, cv::Point2d(p.x - w / 2, p.y), cv::Point2d(p.x + w / 2, b.y), c,
                      cv::FILLED);
      } else if (!s.dx.empty()) {
        const cv::Point2d q =
            to_px(s.x[i] + s.dx[i] * vector_scale, s.y[i] + s.dy[i] * vector_scale);
        cv::arrowedLine(img, p, q, c, 1, cv::LINE_AA, 0, 0.25);
        cv::circle(img, p, 2, c, cv::FILLED, cv::LINE_AA);
      } else {
        cv::circle(img, p, 3, c, cv::FILLED, cv::LINE_AA);
      }
      if (s.line && i > 0) cv::line(img, to_px(s.x[i - 1], s.y[i - 1]), p, c, 1, cv::LINE_AA);
    }
    if (!s.label.empty()) {
      cv::rectangle(img, {area.x + area.width - 250, legend_y - 9},
                    {area.x + area.width - 238, legend_y + 3}, c, cv::FILLED);
      cv::putText(img, s.label, {area.x + area.width - 232, legend_y + 2}, font, 0.45, {0, 0, 0}, 1,
                  cv::LINE_AA);
      legend_y += 18;
    }
  }
  if (!cv::imwrite(path, img)) throw SessionError(path + ": cannot write the PNG plot");
}

}  // namespace ptz::calibration
