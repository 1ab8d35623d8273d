#include "daemon/range_gate.hpp"

#include <gtest/gtest.h>

#include <stdexcept>

namespace ptz::daemon {
namespace {

constexpr std::int64_t kFrameNs = 33'333'333;

// `count` consistent ranges of track 1 around 200 m (sigma 4 m), one per frame from frame `first`.
void remember_steady(RangeGate* gate, int first, int count) {
  for (int i = first; i < first + count; ++i) {
    ASSERT_TRUE(gate->accepts(1, i * kFrameNs, 200.0 + 0.3 * (i % 3), 4.0)) << i;
    gate->remember(1, i * kFrameNs, 200.0 + 0.3 * (i % 3), 4.0);
  }
}

TEST(RangeGate, RefusesAConfidentRangeFarFromTheRecentOnes) {
  RangeGate gate;
  // Before min_history (5) ranges: anything goes.
  for (int i = 0; i < 4; ++i) {
    EXPECT_TRUE(gate.accepts(1, i * kFrameNs, i == 2 ? 120.0 : 200.0, 4.0));
    if (i != 2) gate.remember(1, i * kFrameNs, 200.0, 4.0);
  }
  remember_steady(&gate, 4, 4);
  // 130 m at 1.5 m: the wrong match of the default scenario. 1/130 - 1/200 = 2.7e-3 /m against a
  // combined sigma of 1.1e-4 /m.
  EXPECT_FALSE(gate.accepts(1, 8 * kFrameNs, 130.0, 1.5));
  EXPECT_EQ(gate.refused(), 1u);
  // Consistent within 4 sigma (210 m at 4 m: 1.8 sigma), and a far range whose own sigma covers
  // the difference (400 m at 150 m: 1/400 - 1/200 = -2.5e-3, sigma 9.4e-4 -> 2.7 sigma).
  EXPECT_TRUE(gate.accepts(1, 8 * kFrameNs, 210.0, 4.0));
  EXPECT_TRUE(gate.accepts(1, 8 * kFrameNs, 400.0, 150.0));
  EXPECT_EQ(gate.refused(), 1u);
}

TEST(RangeGate, RefusalsInARowStartTheHistoryAgain) {
  RangeGate gate;
  remember_steady(&gate, 0, 10);
  // The target's range jumped (another target under the same track, or a history of wrong
  // ranges): three refusals, then the history is dropped and the new range is accepted.
  EXPECT_FALSE(gate.accepts(1, 10 * kFrameNs, 120.0, 1.5));
  EXPECT_FALSE(gate.accepts(1, 11 * kFrameNs, 120.0, 1.5));
  EXPECT_FALSE(gate.accepts(1, 12 * kFrameNs, 120.0, 1.5));
  EXPECT_TRUE(gate.accepts(1, 13 * kFrameNs, 120.0, 1.5));
  EXPECT_EQ(gate.refused(), 3u);
  // An accepted range between refusals resets the count.
  RangeGate other;
  remember_steady(&other, 0, 10);
  EXPECT_FALSE(other.accepts(1, 10 * kFrameNs, 120.0, 1.5));
  EXPECT_FALSE(other.accepts(1, 11 * kFrameNs, 120.0, 1.5));
  EXPECT_TRUE(other.accepts(1, 12 * kFrameNs, 200.0, 4.0));
  EXPECT_FALSE(other.accepts(1, 13 * kFrameNs, 120.0, 1.5));
}

// A provisional pairing asks agrees(), its final one accepts(): an exposure refused at both
// counts once, and the provisional asks do not bring the history's drop nearer.
TEST(RangeGate, AgreesJudgesLikeAcceptsButCountsNothing) {
  RangeGate gate;
  remember_steady(&gate, 0, 10);
  for (int i = 0; i < 5; ++i) EXPECT_FALSE(gate.agrees(1, 10 * kFrameNs, 120.0, 1.5));
  EXPECT_TRUE(gate.agrees(1, 10 * kFrameNs, 201.0, 4.0));
  EXPECT_EQ(gate.refused(), 0u);
  // Three exposures, each asked provisionally and then finally: three refusals, then the drop.
  for (int i = 10; i < 13; ++i) {
    EXPECT_FALSE(gate.agrees(1, i * kFrameNs, 120.0, 1.5)) << i;
    EXPECT_FALSE(gate.accepts(1, i * kFrameNs, 120.0, 1.5)) << i;
  }
  EXPECT_EQ(gate.refused(), 3u);
  EXPECT_TRUE(gate.agrees(1, 13 * kFrameNs, 120.0, 1.5)) << "the history was dropped";
}

TEST(RangeGate, ANewTrackOrAGapLongerThanTheWindowStartsEmpty) {
  RangeGate gate;
  remember_steady(&gate, 0, 10);
  EXPECT_TRUE(gate.accepts(2, 10 * kFrameNs, 120.0, 1.5));  // another track
  RangeGate later;
  remember_steady(&later, 0, 10);
  // 0.6 s after the last remembered range: nothing recent (window 0.5 s).
  EXPECT_TRUE(later.accepts(1, 9 * kFrameNs + 600'000'000, 120.0, 1.5));
  EXPECT_EQ(later.refused(), 0u);
}

TEST(RangeGate, OffAtZeroSigmasAndBoundedOverALongWindow) {
  RangeGateOptions off;
  off.gate_sigmas = 0.0;
  RangeGate open(off);
  for (int i = 0; i < 10; ++i) open.remember(1, i * kFrameNs, 200.0, 4.0);
  EXPECT_TRUE(open.accepts(1, 10 * kFrameNs, 120.0, 1.5));
  // A window longer than the history holds: the oldest go, the gate still works.
  RangeGateOptions long_window;
  long_window.window_s = 100.0;
  RangeGate gate(long_window);
  remember_steady(&gate, 0, 200);
  EXPECT_FALSE(gate.accepts(1, 200 * kFrameNs, 120.0, 1.5));
}

TEST(RangeGate, OptionsAreChecked) {
  auto fails = [](auto change) {
    RangeGateOptions o;
    change(o);
    EXPECT_THROW(RangeGate{o}, std::invalid_argument);
  };
  fails([](RangeGateOptions& o) { o.gate_sigmas = -1.0; });
  fails([](RangeGateOptions& o) { o.window_s = 0.0; });
  fails([](RangeGateOptions& o) { o.min_history = 0; });
  fails([](RangeGateOptions& o) { o.min_history = 33; });
  fails([](RangeGateOptions& o) { o.max_consecutive_refusals = 0; });
}

}  // namespace
}  // namespace ptz::daemon
