#pragma once

#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "geometry/anatomy/optical_correction.h"

namespace sclera::test {

/// A surface as a function of (x_A, y_A): its depth z_A [m], NaN where absent.
using SurfaceFn = std::function<double(double x, double y)>;

/// A geometric scan with the given surfaces sampled over `grid` (every node in view, the scan's
/// deepest sample at `bottom` [m]), posed at X_MA (A = M unless given). Nodes are visited row by
/// row (x fastest), each surface in turn.
[[nodiscard]] GeometricScan MakeScan(const std::vector<std::pair<std::string, SurfaceFn>>& surfaces,
                                     const LateralGrid& grid, double bottom,
                                     const RigidTransform& X_MA = RigidTransform::Identity());

}  // namespace sclera::test
