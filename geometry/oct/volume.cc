#include "geometry/oct/volume.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include <Eigen/LU>

namespace sclera {

std::string_view ToString(VoxelType type) {
  switch (type) {
    case VoxelType::kUInt8:
      return "uint8";
    case VoxelType::kUInt16:
      return "uint16";
    case VoxelType::kFloat32:
      return "float";
  }
  return "unknown";
}

int VoxelSize(VoxelType type) {
  switch (type) {
    case VoxelType::kUInt8:
      return 1;
    case VoxelType::kUInt16:
      return 2;
    case VoxelType::kFloat32:
      return 4;
  }
  return 0;
}

Volume::Volume(VoxelType type, const Sizes& sizes, const Eigen::Vector3d& origin_M,
               const Eigen::Matrix3d& directions_M)
    : type_(type), sizes_(sizes), origin_(origin_M) {
  for (int a = 0; a < 3; ++a) {
    if (sizes[a] <= 0) {
      throw std::invalid_argument("volume size along axis " + std::to_string(a) + " is " +
                                  std::to_string(sizes[a]) + ", expected a positive count");
    }
  }
  set_directions(directions_M);
  const auto n = static_cast<std::size_t>(voxel_count());
  switch (type) {
    case VoxelType::kUInt8:
      data_ = std::vector<std::uint8_t>(n, 0);
      break;
    case VoxelType::kUInt16:
      data_ = std::vector<std::uint16_t>(n, 0);
      break;
    case VoxelType::kFloat32:
      data_ = std::vector<float>(n, 0.0f);
      break;
  }
}

void Volume::set_directions(const Eigen::Matrix3d& directions_M) {
  const double scale = directions_M.colwise().norm().prod();
  if (!directions_M.allFinite() || !(scale > 0.0) ||
      std::abs(directions_M.determinant()) < 1e-9 * scale) {
    throw std::invalid_argument(
        "volume axis directions are not three linearly independent finite vectors");
  }
  directions_ = directions_M;
  inverse_directions_ = directions_M.inverse();
}

int Volume::depth_axis() const {
  int best = 0;
  double best_z = -std::numeric_limits<double>::infinity();
  for (int a = 0; a < 3; ++a) {
    const double z = directions_(2, a) / directions_.col(a).norm();
    if (z > best_z) {
      best_z = z;
      best = a;
    }
  }
  return best;
}

std::array<int, 2> Volume::lateral_axes() const {
  const int d = depth_axis();
  std::array<int, 2> out{};
  int k = 0;
  for (int a = 0; a < 3; ++a) {
    if (a != d) out[k++] = a;
  }
  return out;
}

template <typename T>
std::vector<T>& Volume::voxels() {
  if (auto* v = std::get_if<std::vector<T>>(&data_)) return *v;
  throw std::logic_error("volume voxels requested as the wrong type; the volume holds " +
                         std::string(ToString(type_)));
}

template <typename T>
const std::vector<T>& Volume::voxels() const {
  if (const auto* v = std::get_if<std::vector<T>>(&data_)) return *v;
  throw std::logic_error("volume voxels requested as the wrong type; the volume holds " +
                         std::string(ToString(type_)));
}

template std::vector<std::uint8_t>& Volume::voxels<std::uint8_t>();
template std::vector<std::uint16_t>& Volume::voxels<std::uint16_t>();
template std::vector<float>& Volume::voxels<float>();
template const std::vector<std::uint8_t>& Volume::voxels<std::uint8_t>() const;
template const std::vector<std::uint16_t>& Volume::voxels<std::uint16_t>() const;
template const std::vector<float>& Volume::voxels<float>() const;

double Volume::ValueAt(std::int64_t offset) const {
  return std::visit([offset](const auto& v) { return static_cast<double>(v[offset]); }, data_);
}

void Volume::SetValue(std::int64_t offset, double value) {
  std::visit(
      [offset, value](auto& v) {
        using T = typename std::decay_t<decltype(v)>::value_type;
        if constexpr (std::is_floating_point_v<T>) {
          v[offset] = static_cast<T>(value);
        } else {
          const double lo = 0.0, hi = static_cast<double>(std::numeric_limits<T>::max());
          v[offset] = static_cast<T>(std::clamp(std::round(value), lo, hi));
        }
      },
      data_);
}

const std::uint8_t* Volume::bytes() const {
  return std::visit([](const auto& v) { return reinterpret_cast<const std::uint8_t*>(v.data()); },
                    data_);
}

std::uint8_t* Volume::mutable_bytes() {
  return std::visit([](auto& v) { return reinterpret_cast<std::uint8_t*>(v.data()); }, data_);
}

}  // namespace sclera
