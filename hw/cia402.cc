#include "hw/cia402.h"

namespace sclera {

std::string_view ToString(Cia402State state) {
  switch (state) {
    case Cia402State::kNotReadyToSwitchOn:
      return "NotReadyToSwitchOn";
    case Cia402State::kSwitchOnDisabled:
      return "SwitchOnDisabled";
    case Cia402State::kReadyToSwitchOn:
      return "ReadyToSwitchOn";
    case Cia402State::kSwitchedOn:
      return "SwitchedOn";
    case Cia402State::kOperationEnabled:
      return "OperationEnabled";
    case Cia402State::kQuickStopActive:
      return "QuickStopActive";
    case Cia402State::kFaultReactionActive:
      return "FaultReactionActive";
    case Cia402State::kFault:
      return "Fault";
  }
  return "unknown";
}

Cia402State StateFromStatusword(std::uint16_t sw) {
  // The standard's table: bits 6, 3..0 (mask 0x4F) decide the states without the quick stop
  // bit; bits 6, 5, 3..0 (mask 0x6F) the others.
  switch (sw & 0x4F) {
    case 0x00:
      return Cia402State::kNotReadyToSwitchOn;
    case 0x40:
      return Cia402State::kSwitchOnDisabled;
    case 0x0F:
      return Cia402State::kFaultReactionActive;
    case 0x08:
      return Cia402State::kFault;
    default:
      break;
  }
  switch (sw & 0x6F) {
    case 0x21:
      return Cia402State::kReadyToSwitchOn;
    case 0x23:
      return Cia402State::kSwitchedOn;
    case 0x27:
      return Cia402State::kOperationEnabled;
    case 0x07:
      return Cia402State::kQuickStopActive;
    default:
      return Cia402State::kNotReadyToSwitchOn;
  }
}

std::uint16_t StatuswordStateBits(Cia402State state) {
  using namespace statusword;
  switch (state) {
    case Cia402State::kNotReadyToSwitchOn:
      return 0x0000;
    case Cia402State::kSwitchOnDisabled:
      return kSwitchOnDisabledBit;
    case Cia402State::kReadyToSwitchOn:
      return kQuickStopBit | kVoltageEnabledBit | kReadyToSwitchOnBit;
    case Cia402State::kSwitchedOn:
      return kQuickStopBit | kVoltageEnabledBit | kReadyToSwitchOnBit | kSwitchedOnBit;
    case Cia402State::kOperationEnabled:
      return kQuickStopBit | kVoltageEnabledBit | kReadyToSwitchOnBit | kSwitchedOnBit |
             kOperationEnabledBit;
    case Cia402State::kQuickStopActive:
      return kVoltageEnabledBit | kReadyToSwitchOnBit | kSwitchedOnBit | kOperationEnabledBit;
    case Cia402State::kFaultReactionActive:
      return kVoltageEnabledBit | kFaultBit | kReadyToSwitchOnBit | kSwitchedOnBit |
             kOperationEnabledBit;
    case Cia402State::kFault:
      return kFaultBit;
  }
  return 0;
}

Cia402Command DecodeControlword(std::uint16_t cw, std::uint16_t previous) {
  const bool reset_now = (cw & controlword::kFaultResetBit) != 0;
  const bool reset_before = (previous & controlword::kFaultResetBit) != 0;
  if (reset_now) return reset_before ? Cia402Command::kNone : Cia402Command::kFaultReset;
  // Bit 7 is clear from here on; the table's masks over bits 3..0.
  if ((cw & 0x02) == 0x00) return Cia402Command::kDisableVoltage;
  if ((cw & 0x06) == 0x02) return Cia402Command::kQuickStop;
  if ((cw & 0x07) == 0x06) return Cia402Command::kShutdown;
  if ((cw & 0x0F) == 0x07) return Cia402Command::kSwitchOn;
  if ((cw & 0x0F) == 0x0F) return Cia402Command::kEnableOperation;
  return Cia402Command::kNone;
}

void Cia402Drive::PowerUp() {
  if (state_ == Cia402State::kNotReadyToSwitchOn) state_ = Cia402State::kSwitchOnDisabled;
}

Cia402State Cia402Drive::Apply(std::uint16_t cw) {
  const Cia402Command command = DecodeControlword(cw, previous_controlword_);
  previous_controlword_ = cw;
  using C = Cia402Command;
  using S = Cia402State;
  switch (state_) {
    case S::kNotReadyToSwitchOn:
    case S::kFaultReactionActive:
      break;  // automatic transitions only
    case S::kSwitchOnDisabled:
      if (command == C::kShutdown) state_ = S::kReadyToSwitchOn;  // 2
      break;
    case S::kReadyToSwitchOn:
      if (command == C::kSwitchOn) state_ = S::kSwitchedOn;               // 3
      if (command == C::kEnableOperation) state_ = S::kOperationEnabled;  // 3 + 4
      if (command == C::kDisableVoltage || command == C::kQuickStop) {    // 7
        state_ = S::kSwitchOnDisabled;
      }
      break;
    case S::kSwitchedOn:
      if (command == C::kEnableOperation) state_ = S::kOperationEnabled;  // 4
      if (command == C::kShutdown) state_ = S::kReadyToSwitchOn;          // 6
      if (command == C::kDisableVoltage || command == C::kQuickStop) {    // 10
        state_ = S::kSwitchOnDisabled;
      }
      break;
    case S::kOperationEnabled:
      if (command == C::kSwitchOn) state_ = S::kSwitchedOn;              // 5
      if (command == C::kShutdown) state_ = S::kReadyToSwitchOn;         // 8
      if (command == C::kDisableVoltage) state_ = S::kSwitchOnDisabled;  // 9
      if (command == C::kQuickStop) state_ = S::kQuickStopActive;        // 11
      break;
    case S::kQuickStopActive:
      if (command == C::kDisableVoltage) state_ = S::kSwitchOnDisabled;  // 12
      if (command == C::kEnableOperation && quick_stop_option_ == QuickStopOption::kStopAndStay) {
        state_ = S::kOperationEnabled;  // 16
      }
      break;
    case S::kFault:
      if (command == C::kFaultReset) {  // 15
        state_ = S::kSwitchOnDisabled;
        error_code_ = 0;
      }
      break;
  }
  return state_;
}

void Cia402Drive::RaiseFault(std::uint16_t error_code) {
  if (state_ == Cia402State::kFaultReactionActive || state_ == Cia402State::kFault) return;
  error_code_ = error_code;
  // A drive without power on its motor has nothing to react with: it latches the fault at once.
  state_ = power_stage_on() ? Cia402State::kFaultReactionActive : Cia402State::kFault;
}

void Cia402Drive::MotorStopped() {
  if (state_ == Cia402State::kFaultReactionActive) state_ = Cia402State::kFault;  // 14
  if (state_ == Cia402State::kQuickStopActive &&
      quick_stop_option_ == QuickStopOption::kStopThenSwitchOnDisabled) {
    state_ = Cia402State::kSwitchOnDisabled;  // 12
  }
}

bool Cia402Drive::power_stage_on() const {
  return state_ == Cia402State::kOperationEnabled || state_ == Cia402State::kQuickStopActive ||
         state_ == Cia402State::kFaultReactionActive;
}

std::uint16_t ControlwordTowardOperationEnabled(Cia402State state, bool reset_fault) {
  switch (state) {
    case Cia402State::kNotReadyToSwitchOn:
    case Cia402State::kFaultReactionActive:
    case Cia402State::kQuickStopActive:
      return controlword::kDisableVoltage;
    case Cia402State::kSwitchOnDisabled:
      return controlword::kShutdown;
    case Cia402State::kReadyToSwitchOn:
      return controlword::kSwitchOn;
    case Cia402State::kSwitchedOn:
    case Cia402State::kOperationEnabled:
      return controlword::kEnableOperation;
    case Cia402State::kFault:
      return reset_fault ? controlword::kFaultReset : controlword::kDisableVoltage;
  }
  return controlword::kDisableVoltage;
}

}  // namespace sclera
