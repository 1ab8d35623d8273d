#include "daemon/drive_recovery.hpp"

#include <gtest/gtest.h>

#include <stdexcept>
#include <vector>

namespace ptz::daemon {
namespace {

using drivers::AxisState;
using drivers::DriveState;

AxisState axis(DriveState state, bool communication = false) {
  AxisState s;
  s.drive_state = state;
  s.communication_fault = communication;
  return s;
}

TEST(DriveRecovery, OnlyCommunicationFaultsAreClearedByTheDaemon) {
  const AxisState enabled = axis(DriveState::kEnabled);
  // Both master drives missed the heartbeat: cleared.
  EXPECT_TRUE(drive_fault_clearable(std::vector{axis(DriveState::kFault, true),
                                                axis(DriveState::kFault, true), enabled, enabled}));
  // One of them: cleared.
  EXPECT_TRUE(drive_fault_clearable(std::vector{enabled, axis(DriveState::kFault, true), enabled}));
  // A following error next to a heartbeat loss: the operator's.
  EXPECT_FALSE(drive_fault_clearable(
      std::vector{axis(DriveState::kFault, true), axis(DriveState::kFault, false), enabled}));
  // A quick stop nobody asked for, with or without a communication fault.
  EXPECT_FALSE(drive_fault_clearable(std::vector{axis(DriveState::kQuickStop), enabled}));
  EXPECT_FALSE(drive_fault_clearable(
      std::vector{axis(DriveState::kFault, true), axis(DriveState::kQuickStop)}));
  // No fault at all: nothing to clear.
  EXPECT_FALSE(drive_fault_clearable(std::vector{enabled, axis(DriveState::kDisabled)}));
  EXPECT_FALSE(drive_fault_clearable(std::vector<AxisState>{}));
}

TEST(DriveRecovery, ALostDriveIsWaitedForWhateverItsStaleStateSays) {
  const AxisState enabled = axis(DriveState::kEnabled);
  const bool second_lost[] = {false, true, false};
  // Lost with its last state "enabled" (a drive that went silent while it ran): cleared.
  EXPECT_TRUE(drive_fault_clearable(std::vector{enabled, enabled, enabled}, second_lost));
  // Lost with a stale quick stop or fault: its state is not looked at.
  EXPECT_TRUE(drive_fault_clearable(std::vector{enabled, axis(DriveState::kQuickStop), enabled},
                                    second_lost));
  EXPECT_TRUE(drive_fault_clearable(std::vector{enabled, axis(DriveState::kFault, false), enabled},
                                    second_lost));
  // Next to a heartbeat loss: cleared; next to an over-current: the operator's.
  EXPECT_TRUE(drive_fault_clearable(std::vector{axis(DriveState::kFault, true), enabled, enabled},
                                    second_lost));
  EXPECT_FALSE(drive_fault_clearable(std::vector{axis(DriveState::kFault, false), enabled, enabled},
                                     second_lost));
  // An axis that is not lost keeps the rules of the test above.
  EXPECT_FALSE(drive_fault_clearable(std::vector{enabled, enabled, axis(DriveState::kQuickStop)},
                                     second_lost));
  // Nothing lost, nothing in fault: nothing to clear; a short `lost` covers the first axes only.
  const bool none_lost[] = {false, false, false};
  EXPECT_FALSE(drive_fault_clearable(std::vector{enabled, enabled, enabled}, none_lost));
  const bool first_lost[] = {true};
  EXPECT_TRUE(drive_fault_clearable(std::vector{enabled, enabled}, first_lost));
}

TEST(DriveRecovery, BudgetAllowsSoManyPerWindow) {
  constexpr std::int64_t kHour = 3600'000'000'000LL;
  RecoveryBudget budget(2, kHour);
  EXPECT_TRUE(budget.take(10));
  EXPECT_TRUE(budget.take(20));
  EXPECT_FALSE(budget.take(30)) << "a third within the hour";
  EXPECT_EQ(budget.taken(), 2u);
  EXPECT_FALSE(budget.take(9 + kHour)) << "the first is still in (now - window, now]";
  EXPECT_TRUE(budget.take(10 + kHour)) << "the first has left the window";
  EXPECT_FALSE(budget.take(11 + kHour));
  EXPECT_EQ(budget.taken(), 3u);

  RecoveryBudget none(0, kHour);
  EXPECT_FALSE(none.take(0));
  EXPECT_THROW(RecoveryBudget(-1, kHour), std::invalid_argument);
  EXPECT_THROW(RecoveryBudget(1, 0), std::invalid_argument);
}

}  // namespace
}  // namespace ptz::daemon
