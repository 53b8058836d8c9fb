#include "hw/drives.h"
#include "hw/oct_scanner.h"
#include "hw/stage.h"

namespace sclera {

std::string_view DriveName(int drive) {
  switch (drive) {
    case kDriveTheta1:
      return "theta1";
    case kDriveTheta2:
      return "theta2";
    case kDriveD3:
      return "d3";
    case kDriveTheta4:
      return "theta4";
    case kDriveD5:
      return "d5";
    default:
      return "unknown";
  }
}

std::string_view ToString(BusStatus status) {
  switch (status) {
    case BusStatus::kOk:
      return "ok";
    case BusStatus::kWorkingCounterMismatch:
      return "working counter mismatch";
    case BusStatus::kTimeout:
      return "timeout";
    case BusStatus::kNotOperational:
      return "not operational";
  }
  return "unknown";
}

std::string_view ToString(StageState state) {
  switch (state) {
    case StageState::kInPosition:
      return "in position";
    case StageState::kMoving:
      return "moving";
    case StageState::kSetpointRejected:
      return "setpoint rejected";
    case StageState::kFault:
      return "fault";
  }
  return "unknown";
}

std::string_view ToString(ScanStatus status) {
  switch (status) {
    case ScanStatus::kNew:
      return "new";
    case ScanStatus::kNoNewData:
      return "no new data";
    case ScanStatus::kNotRunning:
      return "not running";
    case ScanStatus::kError:
      return "error";
  }
  return "unknown";
}

}  // namespace sclera
