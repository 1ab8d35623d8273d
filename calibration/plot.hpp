// Small PNG plots for calibration reports (OpenCV drawing, no gnuplot needed): scatter series,
// vector fields (residual arrows over an image) and bar charts, with axes, ticks, labels and a
// legend, so that a person can read them next to report.json.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

namespace ptz::calibration {

struct PlotSeries {
  std::string label;
  std::vector<double> x, y;
  std::vector<double> dx, dy;  // vectors (arrows from (x, y) to (x + dx*scale, y + dy*scale))
  bool bars = false;           // y drawn as bars at x
  bool line = false;           // connect the points
  int colour = 0;              // palette index
};

struct Plot {
  std::string title, x_label, y_label;
  std::vector<PlotSeries> series;
  // Fixed axis ranges (else from the data); y_down: image coordinates (y grows downwards).
  bool fixed_range = false;
  double x_min = 0, x_max = 1, y_min = 0, y_max = 1;
  bool y_down = false;
  double vector_scale = 1.0;  // arrow length multiplier (stated in the legend)
  std::string note;           // one extra line under the title
  // Renders and writes a PNG; throws SessionError naming the path when writing fails.
  void save_png(const std::string& path, int width = 900, int height = 650) const;
};

}  // namespace ptz::calibration
