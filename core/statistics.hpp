// Small order statistics for reports and checks (not for hot paths: they copy their input).
#pragma once

#include <algorithm>
#include <vector>

namespace ptz::core {

// The sample's median; for an even size the mean of the two middle values. 0 when empty.
inline double median(std::vector<double> values) {
  if (values.empty()) return 0.0;
  const auto mid = values.begin() + static_cast<std::ptrdiff_t>(values.size() / 2);
  std::nth_element(values.begin(), mid, values.end());
  if (values.size() % 2 == 1) return *mid;
  return 0.5 * (*mid + *std::max_element(values.begin(), mid));  // lower middle: max below mid
}

}  // namespace ptz::core
