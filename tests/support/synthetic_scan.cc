#include "tests/support/synthetic_scan.h"

namespace sclera::test {

GeometricScan MakeScan(const std::vector<std::pair<std::string, SurfaceFn>>& surfaces,
                       const LateralGrid& grid, double bottom, const RigidTransform& X_MA) {
  GeometricScan scan;
  scan.X_MA = X_MA;
  scan.grid = grid;
  scan.in_view.assign(grid.size(), true);
  scan.bottom.assign(grid.size(), static_cast<float>(bottom));
  for (const auto& [label, fn] : surfaces) {
    GeometricSurface s{label, std::vector<float>(grid.size())};
    for (std::int64_t j = 0; j < grid.ny; ++j) {
      for (std::int64_t i = 0; i < grid.nx; ++i) {
        s.z[grid.Index(i, j)] = static_cast<float>(fn(grid.X(i), grid.Y(j)));
      }
    }
    scan.surfaces.push_back(std::move(s));
  }
  return scan;
}

}  // namespace sclera::test
