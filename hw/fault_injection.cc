#include "hw/fault_injection.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include <fmt/format.h>

namespace sclera {
namespace {

bool IsDriveFault(FaultEventKind kind) {
  return kind != FaultEventKind::kStageFault && kind != FaultEventKind::kLatencySpike;
}

std::string TargetName(int target) {
  if (target == FaultEvent::kStageTarget) return "stage";
  if (target == FaultEvent::kBusTarget) return "bus";
  if (target >= 0 && target < kNumDrives) return std::string(DriveName(target));
  return fmt::format("target {}", target);
}

// The problem with `e`, or empty.
std::string Problem(const FaultEvent& e) {
  if (IsDriveFault(e.kind)) {
    if (e.target < 0 || e.target >= kNumDrives) return "expected a joint drive 0 to 4";
  } else if (e.kind == FaultEventKind::kStageFault) {
    if (e.target != FaultEvent::kStageTarget) return "expected the stage (kStageTarget)";
  } else if (e.target != FaultEvent::kBusTarget) {
    return "expected the bus (kBusTarget)";
  }
  if (!std::isfinite(e.t) || e.t < 0.0) return fmt::format("time {} s, expected ≥ 0 s", e.t);
  if (e.magnitude) {
    const double m = *e.magnitude;
    if (e.kind == FaultEventKind::kEncoderJump) {
      if (!std::isfinite(m) || m == 0.0) return fmt::format("jump {}, expected nonzero", m);
    } else if (e.kind == FaultEventKind::kLatencySpike) {
      if (!std::isfinite(m) || !(m > 0.0)) {
        return fmt::format("duration {} s, expected more than 0 s", m);
      }
    } else {
      return "takes no magnitude";
    }
  }
  return {};
}

}  // namespace

std::string_view ToString(FaultEventKind kind) {
  switch (kind) {
    case FaultEventKind::kDriveLoss:
      return "drive_loss";
    case FaultEventKind::kHeartbeatStop:
      return "heartbeat_stop";
    case FaultEventKind::kStaleData:
      return "stale_data";
    case FaultEventKind::kEncoderJump:
      return "encoder_jump";
    case FaultEventKind::kTrackingError:
      return "tracking_error";
    case FaultEventKind::kStageFault:
      return "stage_fault";
    case FaultEventKind::kLatencySpike:
      return "latency_spike";
  }
  return "unknown";
}

std::int64_t EncoderJumpCounts(const FaultEvent& event, const EncoderModel& encoders) noexcept {
  if (!event.magnitude) return FaultEvent::kDefaultEncoderJumpCounts;
  const double counts = std::round(*event.magnitude / encoders.resolution(event.target));
  if (counts == 0.0) return *event.magnitude > 0.0 ? 1 : -1;
  // Far beyond any reading; the reading itself saturates at the 32-bit range.
  return static_cast<std::int64_t>(std::clamp(counts, -1e15, 1e15));
}

FaultSchedule::FaultSchedule(std::vector<FaultEvent> events) : events_(std::move(events)) {
  for (std::size_t i = 0; i < events_.size(); ++i) {
    const std::string problem = Problem(events_[i]);
    if (!problem.empty()) {
      throw std::invalid_argument(fmt::format("fault {} ({} on {}): {}", i,
                                              ToString(events_[i].kind),
                                              TargetName(events_[i].target), problem));
    }
  }
  std::stable_sort(events_.begin(), events_.end(),
                   [](const FaultEvent& a, const FaultEvent& b) { return a.t < b.t; });
}

void FaultSchedule::Apply(double t, SimulatedArm* arm, SimulatedStage* stage) noexcept {
  while (next_ < events_.size() && events_[next_].t <= t) {
    const FaultEvent& e = events_[next_++];
    switch (e.kind) {
      case FaultEventKind::kDriveLoss:
        if (arm) arm->SetDriveLost(e.target, true);
        break;
      case FaultEventKind::kHeartbeatStop:
        if (arm) arm->FreezeHeartbeat(e.target, true);
        break;
      case FaultEventKind::kStaleData:
        if (arm) arm->SetInputsStale(e.target, true);
        break;
      case FaultEventKind::kEncoderJump:
        if (arm) arm->JumpEncoder(e.target, EncoderJumpCounts(e, arm->encoders()));
        break;
      case FaultEventKind::kTrackingError:
        if (arm) arm->SetJammed(e.target, true);
        break;
      case FaultEventKind::kStageFault:
        if (stage) stage->SetFault(true);
        break;
      case FaultEventKind::kLatencySpike: {
        const double duration = e.magnitude.value_or(FaultEvent::kDefaultLatencySpikeDuration);
        if (arm) arm->BeginLatencySpike(duration);
        if (stage) stage->BeginLatencySpike(duration);
        break;
      }
    }
  }
}

}  // namespace sclera
