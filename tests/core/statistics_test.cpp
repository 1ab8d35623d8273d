#include "core/statistics.hpp"

#include <gtest/gtest.h>

namespace ptz::core {
namespace {

TEST(Statistics, MedianOfOddEvenAndEmptySamples) {
  EXPECT_DOUBLE_EQ(median({5.0, 1.0, 3.0}), 3.0);
  EXPECT_DOUBLE_EQ(median({4.0, 1.0, 3.0, 2.0}), 2.5);  // the mean of the two middle values
  EXPECT_DOUBLE_EQ(median({7.0, -1.0}), 3.0);
  EXPECT_DOUBLE_EQ(median({-2.0}), -2.0);
  EXPECT_DOUBLE_EQ(median({}), 0.0);
}

}  // namespace
}  // namespace ptz::core
