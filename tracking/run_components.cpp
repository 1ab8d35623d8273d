#include "tracking/run_components.hpp"

#include <algorithm>
#include <cstring>
#include <stdexcept>

namespace ptz::tracking {

namespace {

// First x in [x, end) with row[x] != 0 (end when none): zero words are skipped 8 bytes at a time.
int skip_zeros(const std::uint8_t* row, int x, int end) {
  while (x < end && (reinterpret_cast<std::uintptr_t>(row + x) & 7u) != 0) {
    if (row[x] != 0) return x;
    ++x;
  }
  while (x + 8 <= end) {
    std::uint64_t word;
    std::memcpy(&word, row + x, sizeof(word));
    if (word != 0) break;
    x += 8;
  }
  while (x < end && row[x] == 0) ++x;
  return x;
}

}  // namespace

int RunComponents::find(int i) {
  while (parent_[i] != i) {
    parent_[i] = parent_[parent_[i]];  // path halving
    i = parent_[i];
  }
  return i;
}

void RunComponents::compute(const cv::Mat& mask) {
  if (mask.type() != CV_8UC1) throw std::invalid_argument("RunComponents: mask must be CV_8UC1");
  runs_.clear();
  parent_.clear();
  components_.clear();
  int prev_begin = 0, prev_end = 0;  // runs of the previous row
  for (int y = 0; y < mask.rows; ++y) {
    const std::uint8_t* row = mask.ptr<std::uint8_t>(y);
    const int begin = static_cast<int>(runs_.size());
    int p = prev_begin;
    for (int x = skip_zeros(row, 0, mask.cols); x < mask.cols; x = skip_zeros(row, x, mask.cols)) {
      const int x0 = x;
      while (x < mask.cols && row[x] != 0) ++x;
      const int id = static_cast<int>(runs_.size());
      runs_.push_back({y, x0, x});
      parent_.push_back(id);
      // Runs of the previous row that touch [x0, x) including diagonally: [x0 - 1, x].
      while (p < prev_end && runs_[p].x1 < x0) ++p;
      for (int q = p; q < prev_end && runs_[q].x0 <= x; ++q) {
        const int a = find(q), b = find(id);
        if (a != b) parent_[std::max(a, b)] = std::min(a, b);
      }
      // The last previous run touched may touch the next run of this row as well: p stays.
    }
    prev_begin = begin;
    prev_end = static_cast<int>(runs_.size());
  }

  // Components in the order of their root (earliest) run, i.e. of their first pixel.
  const int n = static_cast<int>(runs_.size());
  component_.resize(n);
  root_component_.assign(n, -1);
  sum_x_.clear();
  sum_y_.clear();
  for (int i = 0; i < n; ++i) {
    const int r = find(i);
    if (root_component_[r] < 0) {
      root_component_[r] = static_cast<int>(components_.size());
      const Run& run = runs_[i];
      components_.push_back({0, run.x0, run.y, run.x1 - 1, run.y, 0.0, 0.0});
      sum_x_.push_back(0.0);
      sum_y_.push_back(0.0);
    }
    const int c = root_component_[r];
    component_[i] = c;
    const Run& run = runs_[i];
    const int len = run.x1 - run.x0;
    ComponentStats& s = components_[c];
    s.area += len;
    s.left = std::min(s.left, run.x0);
    s.right = std::max(s.right, run.x1 - 1);
    s.bottom = std::max(s.bottom, run.y);
    // Sum of x over the run: len * (x0 + x1 - 1) / 2, exact in double.
    sum_x_[c] += 0.5 * static_cast<double>(len) * (run.x0 + run.x1 - 1);
    sum_y_[c] += static_cast<double>(len) * run.y;
  }
  for (size_t c = 0; c < components_.size(); ++c) {
    components_[c].centroid_x = sum_x_[c] / components_[c].area;
    components_[c].centroid_y = sum_y_[c] / components_[c].area;
  }
}

void RunComponents::paint(const std::vector<std::uint8_t>& keep, std::uint8_t value,
                          cv::Mat* out) const {
  for (size_t i = 0; i < runs_.size(); ++i) {
    const int c = component_[i];
    if (c >= static_cast<int>(keep.size()) || keep[c] == 0) continue;
    const Run& run = runs_[i];
    std::memset(out->ptr<std::uint8_t>(run.y) + run.x0, value,
                static_cast<size_t>(run.x1 - run.x0));
  }
}

}  // namespace ptz::tracking
