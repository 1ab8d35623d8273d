// Template part of ego_motion.hpp.
#pragma once

#include <algorithm>
#include <opencv2/imgproc.hpp>
#include <utility>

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
// The grid is resized into `storage` (grown only when too small, so a caller that keeps it
// allocates nothing per frame: a fresh megabyte-sized buffer costs page faults, milliseconds
// here) and `map` becomes a view of its central part (no copy).
inline void interpolate_grid(const cv::Mat& grid, const GridLayout& layout, cv::Mat* storage,
                             cv::Mat* map) {
  const cv::Size full(layout.cols() * layout.step, layout.rows() * layout.step);
  if (storage->type() != CV_32FC2 || storage->cols < full.width || storage->rows < full.height) {
    storage->create(std::max(full.height, storage->rows), std::max(full.width, storage->cols),
                    CV_32FC2);
  }
  cv::Mat dst = (*storage)(cv::Rect(0, 0, full.width, full.height));
  cv::resize(grid, dst, full, 0, 0, cv::INTER_LINEAR);  // into the view: no reallocation
  *map = dst(cv::Rect(layout.step, layout.step, layout.roi.width, layout.roi.height));
}

// Storage for the dense map of a grid over `roi` with `step` (interpolate_grid's), allocated and
// touched now so that later maps up to this size cost no allocation.
inline void reserve_grid_storage(const cv::Rect& roi, int step, cv::Mat* storage) {
  const GridLayout layout{roi, step};
  storage->create(layout.rows() * layout.step, layout.cols() * layout.step, CV_32FC2);
  storage->setTo(cv::Scalar::all(0));
}

template <typename Fn>
void fill_grid_map(const cv::Rect& roi, int step, Fn&& fn, cv::Mat* map, cv::Mat* grid_buffer,
                   cv::Mat* storage) {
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
  interpolate_grid(*grid_buffer, layout, storage, map);
}

template <typename Fn>
void fill_grid_map(const cv::Rect& roi, int step, Fn&& fn, cv::Mat* map, cv::Mat* grid_buffer) {
  cv::Mat storage;  // the map keeps it alive
  fill_grid_map(roi, step, std::forward<Fn>(fn), map, grid_buffer, &storage);
}

}  // namespace ptz::tracking
