#include "hw/cia402.h"

#include <gtest/gtest.h>

namespace sclera {
namespace {

using S = Cia402State;

// Statuswords as CiA 402 drives report them (state bits plus bit 9 "remote" and, in CSP,
// bit 12), decoded with the standard's masks.
TEST(Cia402, StatuswordsDecodeToTheStandardsStates) {
  EXPECT_EQ(StateFromStatusword(0x0000), S::kNotReadyToSwitchOn);
  EXPECT_EQ(StateFromStatusword(0x0250), S::kSwitchOnDisabled);
  EXPECT_EQ(StateFromStatusword(0x0231), S::kReadyToSwitchOn);
  EXPECT_EQ(StateFromStatusword(0x0233), S::kSwitchedOn);
  EXPECT_EQ(StateFromStatusword(0x1237), S::kOperationEnabled);
  EXPECT_EQ(StateFromStatusword(0x0217), S::kQuickStopActive);
  EXPECT_EQ(StateFromStatusword(0x021F), S::kFaultReactionActive);
  EXPECT_EQ(StateFromStatusword(0x0218), S::kFault);
  // Bits outside the state pattern (warning, target reached, following error) do not matter.
  EXPECT_EQ(StateFromStatusword(0x2CB7), S::kOperationEnabled);
}

TEST(Cia402, StateBitsRoundTrip) {
  for (S s : {S::kNotReadyToSwitchOn, S::kSwitchOnDisabled, S::kReadyToSwitchOn, S::kSwitchedOn,
              S::kOperationEnabled, S::kQuickStopActive, S::kFaultReactionActive, S::kFault}) {
    EXPECT_EQ(StateFromStatusword(StatuswordStateBits(s)), s) << ToString(s);
    EXPECT_EQ(StateFromStatusword(StatuswordStateBits(s) | statusword::kRemoteBit), s);
  }
  // The quick stop bit is active low: set in OperationEnabled, clear in QuickStopActive.
  EXPECT_NE(StatuswordStateBits(S::kOperationEnabled) & statusword::kQuickStopBit, 0);
  EXPECT_EQ(StatuswordStateBits(S::kQuickStopActive) & statusword::kQuickStopBit, 0);
}

TEST(Cia402, ControlwordsDecodeToTheStandardsCommands) {
  EXPECT_EQ(DecodeControlword(0x0006, 0), Cia402Command::kShutdown);
  EXPECT_EQ(DecodeControlword(0x000E, 0), Cia402Command::kShutdown);  // bit 3 is "x"
  EXPECT_EQ(DecodeControlword(0x0007, 0), Cia402Command::kSwitchOn);
  EXPECT_EQ(DecodeControlword(0x000F, 0), Cia402Command::kEnableOperation);
  EXPECT_EQ(DecodeControlword(0x0000, 0), Cia402Command::kDisableVoltage);
  EXPECT_EQ(DecodeControlword(0x000D, 0), Cia402Command::kDisableVoltage);
  EXPECT_EQ(DecodeControlword(0x0002, 0), Cia402Command::kQuickStop);
  EXPECT_EQ(DecodeControlword(0x000B, 0), Cia402Command::kQuickStop);
  EXPECT_EQ(DecodeControlword(0x0080, 0x0000), Cia402Command::kFaultReset);  // rising edge
  EXPECT_EQ(DecodeControlword(0x0080, 0x0080), Cia402Command::kNone);        // held high
}

TEST(Cia402, ShutdownSwitchOnEnableOperation) {
  Cia402Drive d;
  EXPECT_EQ(d.state(), S::kNotReadyToSwitchOn);
  EXPECT_EQ(d.Apply(controlword::kShutdown), S::kNotReadyToSwitchOn);  // still self-testing
  d.PowerUp();
  EXPECT_EQ(d.state(), S::kSwitchOnDisabled);
  EXPECT_EQ(d.Apply(controlword::kEnableOperation), S::kSwitchOnDisabled);  // no shortcut
  EXPECT_EQ(d.Apply(controlword::kShutdown), S::kReadyToSwitchOn);          // 2
  EXPECT_FALSE(d.power_stage_on());
  EXPECT_EQ(d.Apply(controlword::kSwitchOn), S::kSwitchedOn);  // 3
  EXPECT_FALSE(d.power_stage_on());
  EXPECT_EQ(d.Apply(controlword::kEnableOperation), S::kOperationEnabled);  // 4
  EXPECT_TRUE(d.power_stage_on());
  EXPECT_EQ(d.Apply(controlword::kDisableOperation), S::kSwitchedOn);       // 5
  EXPECT_EQ(d.Apply(controlword::kShutdown), S::kReadyToSwitchOn);          // 6
  EXPECT_EQ(d.Apply(controlword::kEnableOperation), S::kOperationEnabled);  // 3 + 4
  EXPECT_EQ(d.Apply(controlword::kShutdown), S::kReadyToSwitchOn);          // 8
  EXPECT_EQ(d.Apply(controlword::kQuickStop), S::kSwitchOnDisabled);        // 7
  d.Apply(controlword::kShutdown);
  d.Apply(controlword::kSwitchOn);
  EXPECT_EQ(d.Apply(controlword::kDisableVoltage), S::kSwitchOnDisabled);  // 10
  d.Apply(controlword::kShutdown);
  d.Apply(controlword::kEnableOperation);
  EXPECT_EQ(d.Apply(controlword::kDisableVoltage), S::kSwitchOnDisabled);  // 9
}

TEST(Cia402, QuickStopEndsInSwitchOnDisabledOrStays) {
  Cia402Drive d;
  d.PowerUp();
  d.Apply(controlword::kShutdown);
  d.Apply(controlword::kEnableOperation);
  EXPECT_EQ(d.Apply(controlword::kQuickStop), S::kQuickStopActive);        // 11
  EXPECT_TRUE(d.power_stage_on());                                         // braking
  EXPECT_EQ(d.Apply(controlword::kEnableOperation), S::kQuickStopActive);  // no 16 with code 2
  d.MotorStopped();
  EXPECT_EQ(d.state(), S::kSwitchOnDisabled);  // 12

  Cia402Drive stay(QuickStopOption::kStopAndStay);
  stay.PowerUp();
  stay.Apply(controlword::kShutdown);
  stay.Apply(controlword::kEnableOperation);
  stay.Apply(controlword::kQuickStop);
  stay.MotorStopped();
  EXPECT_EQ(stay.state(), S::kQuickStopActive);
  EXPECT_EQ(stay.Apply(controlword::kEnableOperation), S::kOperationEnabled);  // 16
  stay.Apply(controlword::kQuickStop);
  EXPECT_EQ(stay.Apply(controlword::kDisableVoltage), S::kSwitchOnDisabled);  // 12
}

TEST(Cia402, FaultReactionFaultAndReset) {
  Cia402Drive d;
  d.PowerUp();
  d.Apply(controlword::kShutdown);
  d.Apply(controlword::kEnableOperation);
  d.RaiseFault(0x8611);  // 13
  EXPECT_EQ(d.state(), S::kFaultReactionActive);
  EXPECT_EQ(d.error_code(), 0x8611);
  d.RaiseFault(0x1234);  // a second fault during the reaction does not replace the first
  EXPECT_EQ(d.error_code(), 0x8611);
  EXPECT_EQ(d.Apply(controlword::kFaultReset), S::kFaultReactionActive);  // not yet
  d.MotorStopped();
  EXPECT_EQ(d.state(), S::kFault);  // 14
  EXPECT_FALSE(d.power_stage_on());
  // Bit 7 was already high: no rising edge, no reset.
  EXPECT_EQ(d.Apply(controlword::kFaultReset), S::kFault);
  EXPECT_EQ(d.Apply(controlword::kEnableOperation), S::kFault);
  EXPECT_EQ(d.Apply(controlword::kFaultReset), S::kSwitchOnDisabled);  // 15
  EXPECT_EQ(d.error_code(), 0);

  // A fault while the power stage is off latches at once.
  Cia402Drive idle;
  idle.PowerUp();
  idle.RaiseFault(0x8700);
  EXPECT_EQ(idle.state(), S::kFault);
}

TEST(Cia402, MasterSequenceReachesOperationEnabled) {
  Cia402Drive d;
  d.PowerUp();
  int cycles = 0;
  while (d.state() != S::kOperationEnabled && cycles < 10) {
    d.Apply(ControlwordTowardOperationEnabled(d.state(), false));
    ++cycles;
  }
  EXPECT_EQ(d.state(), S::kOperationEnabled);
  EXPECT_EQ(cycles, 3);  // shutdown, switch on, enable operation

  d.RaiseFault(0x8611);
  d.MotorStopped();
  d.Apply(ControlwordTowardOperationEnabled(d.state(), false));
  EXPECT_EQ(d.state(), S::kFault);  // a fault is reset only when asked
  d.Apply(ControlwordTowardOperationEnabled(d.state(), true));
  EXPECT_EQ(d.state(), S::kSwitchOnDisabled);
}

}  // namespace
}  // namespace sclera
