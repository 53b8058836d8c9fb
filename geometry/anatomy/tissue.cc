#include "geometry/anatomy/tissue.h"

namespace sclera {

std::string_view ToString(Tissue tissue) {
  switch (tissue) {
    case Tissue::kUnknown:
      return "unknown";
    case Tissue::kAir:
      return "air";
    case Tissue::kAqueous:
      return "aqueous";
    case Tissue::kVitreous:
      return "vitreous";
    case Tissue::kCornea:
      return "cornea";
    case Tissue::kIris:
      return "iris";
    case Tissue::kCapsule:
      return "capsule";
    case Tissue::kLens:
      return "lens";
    case Tissue::kRetina:
      return "retina";
    case Tissue::kChoroid:
      return "choroid";
  }
  return "unknown";
}

std::optional<Tissue> TissueFromString(std::string_view name) {
  for (Tissue t : kAllTissues) {
    if (ToString(t) == name) return t;
  }
  return std::nullopt;
}

int VoxelPriority(Tissue t) {
  switch (t) {
    case Tissue::kCapsule:
      return 9;
    case Tissue::kRetina:
      return 8;
    case Tissue::kCornea:
      return 7;
    case Tissue::kIris:
      return 6;
    case Tissue::kLens:
      return 5;
    case Tissue::kChoroid:
      return 4;
    case Tissue::kUnknown:
      return 3;
    case Tissue::kAqueous:
    case Tissue::kVitreous:
      return 2;
    case Tissue::kAir:
      return 1;
  }
  return 0;
}

std::array<std::uint8_t, 3> TissueColour(Tissue t) {
  switch (t) {
    case Tissue::kUnknown:
      return {128, 128, 128};
    case Tissue::kAir:
      return {200, 230, 255};
    case Tissue::kAqueous:
      return {120, 200, 255};
    case Tissue::kVitreous:
      return {90, 160, 230};
    case Tissue::kCornea:
      return {255, 220, 120};
    case Tissue::kIris:
      return {150, 90, 40};
    case Tissue::kCapsule:
      return {255, 60, 200};
    case Tissue::kLens:
      return {250, 250, 180};
    case Tissue::kRetina:
      return {230, 60, 60};
    case Tissue::kChoroid:
      return {120, 20, 40};
  }
  return {0, 0, 0};
}

}  // namespace sclera
