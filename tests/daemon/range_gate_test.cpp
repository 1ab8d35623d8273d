#include "daemon/range_gate.hpp"

#include <gtest/gtest.h>

#include <cmath>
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
  // A track's first range is taken: there is nothing to compare it with.
  EXPECT_TRUE(gate.accepts(1, 0, 120.0, 1.5));
  RangeGate steady;
  remember_steady(&steady, 0, 8);
  // 130 m at 1.5 m: the wrong match of the default scenario. 1/130 - 1/200 = 2.7e-3 /m against a
  // combined sigma of 1.1e-4 /m.
  EXPECT_FALSE(steady.accepts(1, 8 * kFrameNs, 130.0, 1.5));
  EXPECT_EQ(steady.refused(), 1u);
  // Consistent within 4 sigma (210 m at 4 m: 1.8 sigma), and a far range whose own sigma covers
  // the difference (400 m at 150 m: 1/400 - 1/200 = -2.5e-3, sigma 9.4e-4 -> 2.7 sigma).
  EXPECT_TRUE(steady.accepts(1, 8 * kFrameNs, 210.0, 4.0));
  EXPECT_TRUE(steady.accepts(1, 8 * kFrameNs, 400.0, 150.0));
  EXPECT_EQ(steady.refused(), 1u);
}

// Fewer recent ranges than min_history: the last one used is the reference, widened by what the
// target can cover at max_radial_speed_m_s (50 m/s) since.
TEST(RangeGate, WithFewRecentRangesTheLastOneUsedIsWidenedByTheRadialSpeed) {
  RangeGate young;
  remember_steady(&young, 0, 2);
  EXPECT_FALSE(young.accepts(1, 2 * kFrameNs, 120.0, 1.5)) << "200 m one frame before";
  EXPECT_TRUE(young.accepts(1, 2 * kFrameNs, 201.0, 4.0));
  // 0.6 s after the last range (window 0.5 s): within 200 +- 30 m, and 4 sigma beyond.
  RangeGate gap;
  remember_steady(&gap, 0, 10);
  const std::int64_t later_ns = 9 * kFrameNs + 600'000'000;
  EXPECT_FALSE(gap.agrees(1, later_ns, 120.0, 1.5));
  EXPECT_FALSE(gap.agrees(1, later_ns, 260.0, 1.5));
  EXPECT_TRUE(gap.agrees(1, later_ns, 172.0, 1.5));
  EXPECT_TRUE(gap.agrees(1, later_ns, 229.0, 1.5));
  // 3 s after: 50-350 m reachable.
  EXPECT_TRUE(gap.agrees(1, 9 * kFrameNs + 3'000'000'000, 120.0, 1.5));
  EXPECT_FALSE(gap.agrees(1, 9 * kFrameNs + 3'000'000'000, 40.0, 0.5));
}

// The run that failed a real-time test in CI (heartbeat recovery, 2026-12-24): after a gap in the
// slave's locations, three matches at 121 m (sigma 1.5 m) and then one at 34.5 m (sigma 0.12 m)
// against a true 240 m. Each had fewer than five ranges in the window before it and was taken;
// the 34.5 m one then pointed the slave 400 px off for a second.
TEST(RangeGate, RefusesWrongMatchesAfterAGapInTheRanges) {
  RangeGate gate;
  for (int i = 0; i < 10; ++i) gate.remember(1, i * kFrameNs, 232.0, 5.5);
  const std::int64_t gap_ns = 9 * kFrameNs + 370'000'000;
  for (int i = 0; i < 3; ++i) EXPECT_FALSE(gate.accepts(1, gap_ns + i * kFrameNs, 121.0, 1.5)) << i;
  EXPECT_FALSE(gate.accepts(1, gap_ns + 600'000'000, 34.5, 0.12));
  // The true range again, 2 s after the last one used.
  EXPECT_TRUE(gate.accepts(1, 9 * kFrameNs + 2'000'000'000, 258.0, 7.5));
  EXPECT_EQ(gate.refused(), 4u);
}

TEST(RangeGate, RefusalsInARowThatAgreeBecomeTheHistory) {
  RangeGate gate;
  remember_steady(&gate, 0, 10);
  // The target's range jumped (another target under the same track, or a history of wrong
  // ranges): three refusals that agree, then the fourth like them is accepted.
  EXPECT_FALSE(gate.accepts(1, 10 * kFrameNs, 120.0, 1.5));
  EXPECT_FALSE(gate.accepts(1, 11 * kFrameNs, 120.0, 1.5));
  EXPECT_FALSE(gate.accepts(1, 12 * kFrameNs, 120.0, 1.5));
  EXPECT_TRUE(gate.accepts(1, 13 * kFrameNs, 120.0, 1.5));
  EXPECT_EQ(gate.refused(), 3u);
  gate.remember(1, 13 * kFrameNs, 120.0, 1.5);
  // ... and they are the history now: the old range is the outlier.
  EXPECT_FALSE(gate.agrees(1, 14 * kFrameNs, 200.0, 4.0));
  EXPECT_TRUE(gate.agrees(1, 14 * kFrameNs, 120.5, 1.5));
  // An accepted range between refusals resets the run.
  RangeGate other;
  remember_steady(&other, 0, 10);
  EXPECT_FALSE(other.accepts(1, 10 * kFrameNs, 120.0, 1.5));
  EXPECT_FALSE(other.accepts(1, 11 * kFrameNs, 120.0, 1.5));
  EXPECT_TRUE(other.accepts(1, 12 * kFrameNs, 200.0, 4.0));
  EXPECT_FALSE(other.accepts(1, 13 * kFrameNs, 120.0, 1.5));
  // So does a refusal unlike the run: wrong matches that disagree with each other never pass.
  RangeGate mixed;
  remember_steady(&mixed, 0, 10);
  const double wrong[] = {120.0, 120.0, 60.0, 120.0, 120.0, 120.0};
  for (int i = 0; i < 6; ++i) {
    EXPECT_FALSE(mixed.accepts(1, (10 + i) * kFrameNs, wrong[i], 1.5)) << i;
  }
  EXPECT_TRUE(mixed.accepts(1, 16 * kFrameNs, 120.0, 1.5));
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
  EXPECT_TRUE(gate.agrees(1, 13 * kFrameNs, 120.0, 1.5)) << "like the run of three refusals";
}

TEST(RangeGate, ANewTrackStartsEmpty) {
  RangeGate gate;
  remember_steady(&gate, 0, 10);
  EXPECT_TRUE(gate.accepts(2, 10 * kFrameNs, 120.0, 1.5));  // another track
  EXPECT_EQ(gate.refused(), 0u);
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
  fails([](RangeGateOptions& o) { o.max_consecutive_refusals = 33; });
  fails([](RangeGateOptions& o) { o.max_radial_speed_m_s = -1.0; });
  fails([](RangeGateOptions& o) { o.max_radial_speed_m_s = std::nan(""); });
}

}  // namespace
}  // namespace ptz::daemon
