// Template part of ego_motion.hpp.
#pragma once

#include <opencv2/imgproc.hpp>

namespace ptz::tracking {

inline constexpr float kInvalidMapCoord = -1.0e6f;

// Grid of exact evaluations over `roi` with spacing `step`: grid point (gx, gy), gx in [0, nx + 2),
// sits at destination pixel (roi.x + (gx - 0.5) * step - 0.5, roi.y + (gy - 0.5) * step - 0.5).
// With that layout cv::resize(INTER_LINEAR) of the grid to (n + 2) * step pixels interpolates
// exactly between grid points; the central part [step, step + roi size) is the map.
struct GridLayout {
  cv::Rect roi;
  int step = 8;
  int cols() const { return (roi.width + step - 1) / step + 2; }
  int rows() const { return (roi.height + step - 1) / step + 2; }
  double x(int gx) const { return roi.x + (gx - 0.5) * step - 0.5; }
  double y(int gy) const { return roi.y + (gy - 0.5) * step - 0.5; }
};

// Bilinear interpolation of a CV_32FC2 grid (layout above) to a dense CV_32FC2 map of roi.size().
inline void interpolate_grid(const cv::Mat& grid, const GridLayout& layout, cv::Mat* map) {
  thread_local cv::Mat full;  // reused: a fresh buffer per call costs page faults
  cv::resize(grid, full, cv::Size(layout.cols() * layout.step, layout.rows() * layout.step), 0, 0,
             cv::INTER_LINEAR);
  full(cv::Rect(layout.step, layout.step, layout.roi.width, layout.roi.height)).copyTo(*map);
}

template <typename Fn>
void fill_grid_map(const cv::Rect& roi, int step, Fn&& fn, cv::Mat* map, cv::Mat* grid_buffer) {
  const GridLayout layout{roi, step};
  grid_buffer->create(layout.rows(), layout.cols(), CV_32FC2);
  for (int gy = 0; gy < layout.rows(); ++gy) {
    cv::Vec2f* row = grid_buffer->ptr<cv::Vec2f>(gy);
    for (int gx = 0; gx < layout.cols(); ++gx) {
      const std::optional<Eigen::Vector2d> src = fn(layout.x(gx), layout.y(gy));
      row[gx] = src ? cv::Vec2f(static_cast<float>((*src)(0)), static_cast<float>((*src)(1)))
                    : cv::Vec2f(kInvalidMapCoord, kInvalidMapCoord);
    }
  }
  interpolate_grid(*grid_buffer, layout, map);
}

}  // namespace ptz::tracking
