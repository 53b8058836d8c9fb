#include "geometry/kinematics/ik_result.h"

namespace sclera {

std::string_view ToString(IkStatus status) {
  switch (status) {
    case IkStatus::kConverged:
      return "converged";
    case IkStatus::kAtLimit:
      return "at_limit";
    case IkStatus::kUnreachable:
      return "unreachable";
    case IkStatus::kNotConverged:
      return "not_converged";
  }
  return "unknown";
}

}  // namespace sclera
