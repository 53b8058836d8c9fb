#pragma once

#include <cstdint>
#include <string_view>

namespace sclera {

/// The CiA 402 (IEC 61800-7-201) power drive state machine: the states a drive reports in its
/// statusword (object 0x6041) and the commands a master writes into its controlword (0x6040).
/// The drives of the arm run it in cyclic synchronous position mode (CSP, 0x6060 = 8).
///
/// Transitions (numbers as in the standard):
///   0  start → NotReadyToSwitchOn            automatic (power up)
///   1  NotReadyToSwitchOn → SwitchOnDisabled  automatic (self-test done)
///   2  SwitchOnDisabled → ReadyToSwitchOn     Shutdown
///   3  ReadyToSwitchOn → SwitchedOn           Switch on (with 0x0F: 3 then 4)
///   4  SwitchedOn → OperationEnabled          Enable operation
///   5  OperationEnabled → SwitchedOn          Disable operation
///   6  SwitchedOn → ReadyToSwitchOn           Shutdown
///   7  ReadyToSwitchOn → SwitchOnDisabled     Disable voltage or Quick stop
///   8  OperationEnabled → ReadyToSwitchOn     Shutdown
///   9  OperationEnabled → SwitchOnDisabled    Disable voltage
///   10 SwitchedOn → SwitchOnDisabled          Disable voltage or Quick stop
///   11 OperationEnabled → QuickStopActive     Quick stop
///   12 QuickStopActive → SwitchOnDisabled     Disable voltage, or automatic once stopped
///                                             (quick stop option codes 1–4)
///   13 any → FaultReactionActive              a fault
///   14 FaultReactionActive → Fault            automatic once the fault reaction ends
///   15 Fault → SwitchOnDisabled               Fault reset (rising edge of bit 7)
///   16 QuickStopActive → OperationEnabled     Enable operation (option codes 5–8)
enum class Cia402State : std::uint8_t {
  kNotReadyToSwitchOn,
  kSwitchOnDisabled,
  kReadyToSwitchOn,
  kSwitchedOn,
  kOperationEnabled,
  kQuickStopActive,
  kFaultReactionActive,
  kFault,
};

/// "NotReadyToSwitchOn", "SwitchOnDisabled", … (the standard's names).
[[nodiscard]] std::string_view ToString(Cia402State state);

/// Controlword (0x6040) bits and the standard device control commands.
namespace controlword {
inline constexpr std::uint16_t kSwitchOnBit = 1u << 0;
inline constexpr std::uint16_t kEnableVoltageBit = 1u << 1;
inline constexpr std::uint16_t kQuickStopBit = 1u << 2;  ///< active low: 0 requests a quick stop
inline constexpr std::uint16_t kEnableOperationBit = 1u << 3;
inline constexpr std::uint16_t kFaultResetBit = 1u << 7;  ///< acts on its rising edge

inline constexpr std::uint16_t kShutdown = 0x0006;
inline constexpr std::uint16_t kSwitchOn = 0x0007;
inline constexpr std::uint16_t kDisableOperation = 0x0007;  ///< the same bits as kSwitchOn
inline constexpr std::uint16_t kEnableOperation = 0x000F;   ///< also "switch on + enable"
inline constexpr std::uint16_t kDisableVoltage = 0x0000;
inline constexpr std::uint16_t kQuickStop = 0x0002;
inline constexpr std::uint16_t kFaultReset = 0x0080;
}  // namespace controlword

/// Statusword (0x6041) bits. Bits 10, 12 and 13 have their cyclic synchronous position meaning.
namespace statusword {
inline constexpr std::uint16_t kReadyToSwitchOnBit = 1u << 0;
inline constexpr std::uint16_t kSwitchedOnBit = 1u << 1;
inline constexpr std::uint16_t kOperationEnabledBit = 1u << 2;
inline constexpr std::uint16_t kFaultBit = 1u << 3;
inline constexpr std::uint16_t kVoltageEnabledBit = 1u << 4;
inline constexpr std::uint16_t kQuickStopBit = 1u << 5;  ///< active low: 0 while quick stopping
inline constexpr std::uint16_t kSwitchOnDisabledBit = 1u << 6;
inline constexpr std::uint16_t kWarningBit = 1u << 7;
inline constexpr std::uint16_t kRemoteBit = 1u << 9;  ///< the controlword is being obeyed
inline constexpr std::uint16_t kInternalLimitActiveBit = 1u << 11;  ///< target clipped (0x607D)
/// CSP: 1 while the drive follows the target position (0: target ignored).
inline constexpr std::uint16_t kDriveFollowsCommandBit = 1u << 12;
inline constexpr std::uint16_t kFollowingErrorBit = 1u << 13;
}  // namespace statusword

/// The state a statusword reports, decoded with the standard's masks (bits 0–3, 5, 6).
/// A pattern the standard does not define reads as kNotReadyToSwitchOn.
[[nodiscard]] Cia402State StateFromStatusword(std::uint16_t statusword);

/// The state bits (0–6) of the statusword of a drive in `state`; OR in the other bits.
[[nodiscard]] std::uint16_t StatuswordStateBits(Cia402State state);

/// The device control command a controlword carries (the standard's decoding table).
enum class Cia402Command : std::uint8_t {
  kNone,             ///< a pattern with no meaning in the table (e.g. bit 7 held high)
  kShutdown,         ///< 0bx…0110
  kSwitchOn,         ///< 0b0…0111, also "disable operation"
  kEnableOperation,  ///< 0b0…1111, also "switch on + enable operation"
  kDisableVoltage,   ///< 0bx…xx0x
  kQuickStop,        ///< 0bx…x01x
  kFaultReset,       ///< a rising edge of bit 7
};

/// Decodes `controlword` given the previous cycle's (needed for the fault reset edge).
[[nodiscard]] Cia402Command DecodeControlword(std::uint16_t controlword,
                                              std::uint16_t previous_controlword);

/// What a drive does after a quick stop (object 0x605A, the two behaviours the arm uses).
enum class QuickStopOption : std::uint8_t {
  kStopThenSwitchOnDisabled,  ///< option code 2: stop on the quick stop ramp, then transition 12
  kStopAndStay,               ///< option code 6: stop on the ramp and stay in QuickStopActive
};

/// The drive side of the state machine: what a drive's firmware does with each controlword.
/// Motion events (the quick stop or fault reaction having brought the motor to rest) are
/// reported by the caller that runs the motor. A value type; never throws, never allocates.
class Cia402Drive {
 public:
  explicit Cia402Drive(
      QuickStopOption quick_stop_option = QuickStopOption::kStopThenSwitchOnDisabled)
      : quick_stop_option_(quick_stop_option) {}

  [[nodiscard]] Cia402State state() const { return state_; }
  /// The active error code (0x603F); 0 when no fault is latched.
  [[nodiscard]] std::uint16_t error_code() const { return error_code_; }

  /// Transition 1: the drive finished its self-test after power up.
  void PowerUp();

  /// Applies one cycle's controlword; returns the state afterwards.
  Cia402State Apply(std::uint16_t controlword);

  /// Transition 13: a fault with CiA 402 error code `error_code` (e.g. 0x8611 following error,
  /// 0x8700 sync lost). Ignored while a fault is already being handled.
  void RaiseFault(std::uint16_t error_code);

  /// The motor came to rest: ends a quick stop (transition 12 with option code 2) or a fault
  /// reaction (transition 14).
  void MotorStopped();

  /// True when the power stage drives the motor (OperationEnabled, QuickStopActive,
  /// FaultReactionActive); in every other state the motor is held and does not move.
  [[nodiscard]] bool power_stage_on() const;

 private:
  QuickStopOption quick_stop_option_;
  Cia402State state_ = Cia402State::kNotReadyToSwitchOn;
  std::uint16_t previous_controlword_ = 0;
  std::uint16_t error_code_ = 0;
};

/// The controlword a master sends to bring a drive in `state` one transition closer to
/// OperationEnabled: shutdown → switch on → enable operation. From Fault it sends a fault
/// reset only when `reset_fault` (the reset acts on a rising edge: a drive that stays in Fault
/// needs a cycle with bit 7 clear before the next attempt); otherwise disable voltage. From
/// QuickStopActive it sends disable voltage.
[[nodiscard]] std::uint16_t ControlwordTowardOperationEnabled(Cia402State state, bool reset_fault);

}  // namespace sclera
