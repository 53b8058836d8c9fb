#pragma once

#include <array>
#include <cstdint>
#include <string_view>

#include "hw/cia402.h"

namespace sclera {

/// Index of each joint drive of an arm: the four arm joints of a JointVector (θ1, θ2, d3, θ4)
/// and the tool-function drive d5 (grasp, inject).
enum DriveIndex : int { kDriveTheta1 = 0, kDriveTheta2, kDriveD3, kDriveTheta4, kDriveD5 };
inline constexpr int kNumDrives = 5;

/// "theta1", "theta2", "d3", "theta4", "d5".
[[nodiscard]] std::string_view DriveName(int drive);

/// What the master writes to one joint drive each cycle (its RxPDO): the CiA 402 controlword
/// (0x6040) and, in cyclic synchronous position mode, the target position (0x607A) in encoder
/// counts at the robot file's resolution (EncoderModel).
struct JointDriveCommand {
  std::uint16_t controlword = controlword::kDisableVoltage;
  std::int32_t target_position = 0;  ///< [count]
};

/// What one joint drive reports each cycle (its TxPDO).
struct JointDriveFeedback {
  std::int32_t position_actual = 0;  ///< 0x6064 [count]
  std::uint16_t statusword = 0;      ///< 0x6041
  std::uint16_t error_code = 0;      ///< 0x603F; 0 without a fault
  /// The drive's cycle counter: +1 (mod 2¹⁶) per bus cycle the drive processed. A counter that
  /// stops while frames are exchanged means the drive no longer runs its cycle.
  std::uint16_t heartbeat = 0;
};

/// One cycle's process data of all drives of an arm.
struct ArmDriveCommand {
  std::array<JointDriveCommand, kNumDrives> drives;
};
struct ArmDriveFeedback {
  std::array<JointDriveFeedback, kNumDrives> drives;
  /// When the inputs were latched, on the bus clock [s] (distributed-clock time on a real bus;
  /// simulated time in the simulator).
  double time = 0.0;
};

/// Outcome of one process-data exchange; the 1 kHz path branches on it, never on exceptions.
enum class BusStatus : std::uint8_t {
  kOk,                      ///< every drive read its outputs and wrote its inputs
  kWorkingCounterMismatch,  ///< a drive missed the frame: the feedback is not all fresh
  kTimeout,                 ///< no frame came back within the cycle
  kNotOperational,          ///< the bus is not in EtherCAT state OP
};

/// "ok", "working counter mismatch", "timeout", "not operational".
[[nodiscard]] std::string_view ToString(BusStatus status);

/// The joint drives of one arm, as the executor sees them: once per control cycle (1 kHz) it
/// writes every drive's command and reads every drive's feedback. The simulated robot
/// (SimulatedArm) and an EtherCAT backend implement it; hw/README.md describes how the
/// process data maps onto CiA 402 objects and PDOs.
///
/// Implementations never throw and never allocate in Exchange().
class ArmDrives {
 public:
  virtual ~ArmDrives() = default;

  /// One bus cycle: sends `command`, fills `feedback` with the drives' latest inputs and
  /// returns how the exchange went. A real backend returns at once (the caller paces the
  /// cycle); the simulator advances its simulated time by one cycle.
  [[nodiscard]] virtual BusStatus Exchange(const ArmDriveCommand& command,
                                           ArmDriveFeedback* feedback) noexcept = 0;

  /// The bus cycle period [s] (1 ms on the IRISS arm).
  [[nodiscard]] virtual double cycle_period() const = 0;
};

}  // namespace sclera
