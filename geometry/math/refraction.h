#pragma once

#include <cmath>

#include <Eigen/Core>

namespace sclera {

/// Snell's law in vector form: the unit direction `d` of a ray meeting a surface of unit normal
/// `n` (either orientation), going from index n1 into index n2. Where total internal reflection
/// would occur (never at the eye's index steps taken from the lower index) `d` is returned.
[[nodiscard]] inline Eigen::Vector3d Refract(const Eigen::Vector3d& d, Eigen::Vector3d n, double n1,
                                             double n2) {
  double cos_i = -n.dot(d);
  if (cos_i < 0.0) {
    n = -n;
    cos_i = -cos_i;
  }
  const double eta = n1 / n2;
  const double k = 1.0 - eta * eta * (1.0 - cos_i * cos_i);
  if (k < 0.0) return d;
  return (eta * d + (eta * cos_i - std::sqrt(k)) * n).normalized();
}

}  // namespace sclera
