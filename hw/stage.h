#pragma once

#include <cstdint>
#include <string_view>

#include <Eigen/Core>

#include "hw/drives.h"

namespace sclera {

/// The setpoint of an arm's XYZ stage: a stage reading along its axes S [m], in
/// [0, travel] per axis (StageDescription).
struct StageCommand {
  Eigen::Vector3d setpoint = Eigen::Vector3d::Zero();
};

/// What the stage's controller reports.
enum class StageState : std::uint8_t {
  kInPosition,        ///< at rest at the setpoint
  kMoving,            ///< travelling toward the setpoint
  kSetpointRejected,  ///< the last setpoint lay outside the travel; the stage holds its position
  kFault,             ///< the controller stopped the axes (limit switch, amplifier); no motion
};

/// "in position", "moving", "setpoint rejected", "fault".
[[nodiscard]] std::string_view ToString(StageState state);

struct StageFeedback {
  /// The stage's own reading along S [m]: what its encoders say, not where it truly is (the
  /// stage's accuracy and precision are the difference).
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  StageState state = StageState::kInPosition;
  double time = 0.0;  ///< when the reading was latched, on the bus clock [s]
};

/// An arm's XYZ stage, exchanged once per control cycle like the joint drives. Implementations
/// never throw and never allocate in Exchange().
class XyzStage {
 public:
  virtual ~XyzStage() = default;

  /// Sends `command` and fills `feedback` with the latest reading.
  [[nodiscard]] virtual BusStatus Exchange(const StageCommand& command,
                                           StageFeedback* feedback) noexcept = 0;
  /// The latest feedback received, without sending a setpoint: what a master looks at before
  /// it commands anything (a real backend: the inputs of the last frame).
  [[nodiscard]] virtual StageFeedback Reading() const noexcept = 0;
};

}  // namespace sclera
