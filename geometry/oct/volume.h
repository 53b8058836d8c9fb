#pragma once

#include <array>
#include <cstdint>
#include <string_view>
#include <variant>
#include <vector>

#include <Eigen/Core>

namespace sclera {

/// Voxel types an OCT volume can hold.
enum class VoxelType { kUInt8, kUInt16, kFloat32 };

/// "uint8", "uint16", "float".
[[nodiscard]] std::string_view ToString(VoxelType type);
/// Bytes per voxel.
[[nodiscard]] int VoxelSize(VoxelType type);

/// A 3-D image sampled on a regular grid, posed in the OCT frame M.
///
/// Voxel (i0, i1, i2) is stored at i0 + n0·(i1 + n1·i2): axis 0 varies fastest, as in NRRD.
/// Its centre lies at p_M = origin + D · (i0, i1, i2)ᵀ, where column a of D is the step along
/// axis a in M (spacing × unit direction) [m]. Axes may come in any order; the A-scan (depth)
/// axis is the one whose direction is closest to M's +z (depth_axis()), and the two others are
/// the lateral axes, kept in the volume's order. A copyable value type.
class Volume {
 public:
  using Sizes = std::array<std::int64_t, 3>;

  Volume() = default;
  /// A zero-filled volume. @throws std::invalid_argument for a non-positive size or a grid
  /// whose step vectors are not linearly independent.
  Volume(VoxelType type, const Sizes& sizes, const Eigen::Vector3d& origin_M,
         const Eigen::Matrix3d& directions_M);

  [[nodiscard]] VoxelType type() const { return type_; }
  [[nodiscard]] const Sizes& sizes() const { return sizes_; }
  [[nodiscard]] std::int64_t size(int axis) const { return sizes_[axis]; }
  [[nodiscard]] std::int64_t voxel_count() const { return sizes_[0] * sizes_[1] * sizes_[2]; }
  [[nodiscard]] std::size_t byte_count() const {
    return static_cast<std::size_t>(voxel_count()) * static_cast<std::size_t>(VoxelSize(type_));
  }

  /// Position in M of voxel (0, 0, 0)'s centre [m].
  [[nodiscard]] const Eigen::Vector3d& origin() const { return origin_; }
  /// Columns: the step along each axis, in M [m].
  [[nodiscard]] const Eigen::Matrix3d& directions() const { return directions_; }
  /// Length of one step along `axis` [m].
  [[nodiscard]] double spacing(int axis) const { return directions_.col(axis).norm(); }
  void set_origin(const Eigen::Vector3d& origin_M) { origin_ = origin_M; }
  /// @throws std::invalid_argument when the columns are not linearly independent.
  void set_directions(const Eigen::Matrix3d& directions_M);

  /// The A-scan (depth) axis: the axis whose direction is closest to +z_M.
  [[nodiscard]] int depth_axis() const;
  /// The two lateral axes, in the volume's order.
  [[nodiscard]] std::array<int, 2> lateral_axes() const;

  /// p_M of a (fractional) voxel index.
  [[nodiscard]] Eigen::Vector3d IndexToM(const Eigen::Vector3d& index) const {
    return origin_ + directions_ * index;
  }
  /// The (fractional) voxel index of a point in M.
  [[nodiscard]] Eigen::Vector3d MToIndex(const Eigen::Vector3d& p_M) const {
    return inverse_directions_ * (p_M - origin_);
  }

  /// Linear offset of voxel (i0, i1, i2).
  [[nodiscard]] std::int64_t Offset(std::int64_t i0, std::int64_t i1, std::int64_t i2) const {
    return i0 + sizes_[0] * (i1 + sizes_[1] * i2);
  }
  [[nodiscard]] bool Contains(std::int64_t i0, std::int64_t i1, std::int64_t i2) const {
    return i0 >= 0 && i1 >= 0 && i2 >= 0 && i0 < sizes_[0] && i1 < sizes_[1] && i2 < sizes_[2];
  }

  /// The voxels as T (which must match type(): uint8_t, uint16_t or float).
  /// @throws std::logic_error when T does not match.
  template <typename T>
  [[nodiscard]] std::vector<T>& voxels();
  template <typename T>
  [[nodiscard]] const std::vector<T>& voxels() const;

  /// Voxel value at a linear offset, as double, whatever the type.
  [[nodiscard]] double ValueAt(std::int64_t offset) const;
  [[nodiscard]] double ValueAt(std::int64_t i0, std::int64_t i1, std::int64_t i2) const {
    return ValueAt(Offset(i0, i1, i2));
  }
  /// Sets the voxel at `offset` from a double (rounded and clamped for integer types).
  void SetValue(std::int64_t offset, double value);

  /// Raw bytes of the voxel data (little-endian host order).
  [[nodiscard]] const std::uint8_t* bytes() const;
  [[nodiscard]] std::uint8_t* mutable_bytes();

 private:
  VoxelType type_ = VoxelType::kUInt8;
  Sizes sizes_ = {0, 0, 0};
  Eigen::Vector3d origin_ = Eigen::Vector3d::Zero();
  Eigen::Matrix3d directions_ = Eigen::Matrix3d::Identity();
  Eigen::Matrix3d inverse_directions_ = Eigen::Matrix3d::Identity();
  std::variant<std::vector<std::uint8_t>, std::vector<std::uint16_t>, std::vector<float>> data_;
};

}  // namespace sclera
