#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string_view>

namespace sclera {

/// The tissue labels of the anatomy model. Free labels are fluid or air the tool may move
/// through; every other label is tissue, and `kUnknown` is where the scan saw nothing (a shadow,
/// outside the field of view, beyond the depth range), which the planner treats as forbidden
/// unless the task says otherwise.
enum class Tissue : std::uint8_t {
  kUnknown = 0,
  kAir,       ///< outside the eye, above the cornea (free)
  kAqueous,   ///< anterior and posterior chamber (free)
  kVitreous,  ///< vitreous cavity (free)
  kCornea,    ///< epithelium to endothelium
  kIris,
  kCapsule,  ///< the lens capsule: anterior and posterior, with their thickness
  kLens,     ///< cortex and nucleus, inside the capsule
  kRetina,   ///< ILM to the RPE's inner boundary
  kChoroid,  ///< below the RPE's inner boundary
};
inline constexpr int kNumTissues = 10;

/// All labels, in enum order.
inline constexpr std::array<Tissue, kNumTissues> kAllTissues = {
    Tissue::kUnknown, Tissue::kAir,     Tissue::kAqueous, Tissue::kVitreous, Tissue::kCornea,
    Tissue::kIris,    Tissue::kCapsule, Tissue::kLens,    Tissue::kRetina,   Tissue::kChoroid};

/// "unknown", "air", "aqueous", "vitreous", "cornea", "iris", "capsule", "lens", "retina",
/// "choroid".
[[nodiscard]] std::string_view ToString(Tissue tissue);
/// The label with that name, or nullopt.
[[nodiscard]] std::optional<Tissue> TissueFromString(std::string_view name);

/// Air, aqueous and vitreous: fluid the tool may move through.
[[nodiscard]] constexpr bool IsFree(Tissue t) {
  return t == Tissue::kAir || t == Tissue::kAqueous || t == Tissue::kVitreous;
}

/// A set of labels as a bit mask (bit i: Tissue i).
class TissueSet {
 public:
  constexpr TissueSet() = default;
  constexpr TissueSet(std::initializer_list<Tissue> tissues) {
    for (Tissue t : tissues) bits_ |= Bit(t);
  }
  /// Every tissue label and `kUnknown`: what a planner must not touch by default.
  [[nodiscard]] static constexpr TissueSet Obstacles() {
    TissueSet s;
    for (Tissue t : kAllTissues) {
      if (!IsFree(t)) s.bits_ |= Bit(t);
    }
    return s;
  }
  [[nodiscard]] constexpr bool contains(Tissue t) const { return (bits_ & Bit(t)) != 0; }
  constexpr void insert(Tissue t) { bits_ |= Bit(t); }
  constexpr void erase(Tissue t) { bits_ &= static_cast<std::uint16_t>(~Bit(t)); }
  [[nodiscard]] constexpr bool empty() const { return bits_ == 0; }
  [[nodiscard]] constexpr std::uint16_t bits() const { return bits_; }

 private:
  static constexpr std::uint16_t Bit(Tissue t) {
    return static_cast<std::uint16_t>(1u << static_cast<unsigned>(t));
  }
  std::uint16_t bits_ = 0;
};

/// Which label a voxel shows when several meet inside it: thin membranes first (so that a
/// capsule thinner than a voxel is never lost), then the other tissues, then unknown, then
/// fluid. Higher wins.
[[nodiscard]] int VoxelPriority(Tissue t);

/// A display colour per label (octovis, PLY, pictures), RGB.
[[nodiscard]] std::array<std::uint8_t, 3> TissueColour(Tissue t);

}  // namespace sclera
