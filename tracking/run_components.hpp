// 8-connected components of a sparse binary mask from its horizontal runs (union-find over runs).
//
// The detector's foreground is mostly empty: scanning it a word at a time for runs and joining
// overlapping runs of consecutive rows costs a fraction of a full-image labelling
// (cv::connectedComponentsWithStats labels every pixel, background included). Gives the same
// components, areas, boxes and centroids; no label image. Buffers are kept between calls.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

namespace ptz::tracking {

struct ComponentStats {
  int area = 0;                               // pixels
  int left = 0, top = 0;                      // bounding box, inclusive
  int right = 0, bottom = 0;                  // bounding box, inclusive
  double centroid_x = 0.0, centroid_y = 0.0;  // mean pixel position
  int width() const { return right - left + 1; }
  int height() const { return bottom - top + 1; }
};

class RunComponents {
 public:
  // Components of the non-zero pixels of `mask` (CV_8UC1), in the raster order of their first
  // pixel.
  void compute(const cv::Mat& mask);
  const std::vector<ComponentStats>& components() const { return components_; }
  // Sets the pixels of every component i with keep[i] != 0 to `value` in `out` (the mask's size,
  // CV_8UC1); other pixels are left as they are.
  void paint(const std::vector<std::uint8_t>& keep, std::uint8_t value, cv::Mat* out) const;

 private:
  struct Run {
    int y, x0, x1;  // pixels [x0, x1) of row y
  };
  int find(int i);
  std::vector<Run> runs_;
  std::vector<int> parent_;     // union-find over runs; a root is its set's earliest run
  std::vector<int> component_;  // run -> component index
  std::vector<int> root_component_;
  std::vector<ComponentStats> components_;
  std::vector<double> sum_x_, sum_y_;
};

}  // namespace ptz::tracking
