#include "geometry/anatomy/anatomy_model.h"

#include "geometry/anatomy/height_slab.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <thread>
#include <utility>

#include <fmt/format.h>
#include <octomap/OcTree.h>

namespace sclera {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr float kNaNf = std::numeric_limits<float>::quiet_NaN();
constexpr float kInff = std::numeric_limits<float>::infinity();

// A tree whose nodes we create directly, top-down: every node is either a leaf holding one
// label or has all eight children (a pruned tree by construction).
class LabelTree : public octomap::OcTree {
 public:
  using octomap::OcTree::OcTree;
  octomap::OcTreeNode* EnsureRoot() {
    if (root == nullptr) {
      root = new octomap::OcTreeNode();
      tree_size = 1;
      size_changed = true;
    }
    return root;
  }
  /// Node counts of trees used only as node factories on this tree's nodes (see BuildOctree).
  void AddNodes(const LabelTree& factory) {
    tree_size += factory.tree_size;
    size_changed = true;
  }
  /// A tree used as a node factory never owns a root; its count starts at zero.
  void StartFactory() { tree_size = 0; }
};

}  // namespace

struct AnatomyModel::Piece {
  Tissue label = Tissue::kUnknown;
  bool outside = false;                    // the region beyond what the scan observed laterally
  std::vector<float> raw_top, raw_bottom;  // per node; NaN: piece absent there
  std::vector<bool> present;
  HeightSlab solid;  // the piece as a solid (absent nodes' depths filled from the present ones)
};

AnatomyModel::AnatomyModel(const GeometricScan& scan, EyeKind kind, const AnatomyOptions& options)
    : scan_(scan), kind_(kind), options_(options) {
  if (!(options_.resolution > 0.0) || !std::isfinite(options_.resolution)) {
    throw std::invalid_argument("anatomy model: the resolution must be positive");
  }
  for (double m : options_.margins) {
    if (!(m >= 0.0) || !std::isfinite(m)) {
      throw std::invalid_argument("anatomy model: margins must be finite and ≥ 0");
    }
  }
  if (options_.capsulorhexis &&
      !(options_.capsulorhexis->radius >= 0.0 && std::isfinite(options_.capsulorhexis->radius) &&
        options_.capsulorhexis->centre_M.allFinite())) {
    throw std::invalid_argument(
        "anatomy model: the capsulorhexis needs a finite centre and a "
        "radius ≥ 0");
  }
  if (scan_.grid.size() == 0 ||
      scan_.in_view.size() != static_cast<std::size_t>(scan_.grid.size()) ||
      scan_.bottom.size() != static_cast<std::size_t>(scan_.grid.size())) {
    throw std::invalid_argument("anatomy model: the scan's grid is empty or inconsistent");
  }
  X_AM_ = scan_.X_MA.inverse();
  BuildPieces();
  if (options_.build_octree) BuildOctree();
}

AnatomyModel::~AnatomyModel() = default;
AnatomyModel::AnatomyModel(AnatomyModel&&) noexcept = default;
AnatomyModel& AnatomyModel::operator=(AnatomyModel&&) noexcept = default;

namespace {

// Depth range [z_in, z_out] over which the vertical line (x, y) in A meets the occluder's
// cylinder (from the tip back); false when it misses.
bool VerticalHit(const Occluder& o_A, double x, double y, double* z_out) {
  const Eigen::Vector3d& u = o_A.axis;
  // Point on the line: q(z) = (x, y, z); w = q − tip = w0 + z·e_z.
  const Eigen::Vector3d w0(x - o_A.tip.x(), y - o_A.tip.y(), -o_A.tip.z());
  const Eigen::Vector3d ez = Eigen::Vector3d::UnitZ();
  // Perpendicular part: w − (w·u)u, linear in z: a0 + z·a1.
  const Eigen::Vector3d a0 = w0 - w0.dot(u) * u;
  const Eigen::Vector3d a1 = ez - ez.dot(u) * u;
  const double A = a1.squaredNorm(), B = 2.0 * a0.dot(a1),
               C = a0.squaredNorm() - o_A.radius * o_A.radius;
  double lo = -kInf, hi = kInf;
  if (A < 1e-18) {
    if (C > 0.0) return false;
  } else {
    const double disc = B * B - 4.0 * A * C;
    if (disc < 0.0) return false;
    const double s = std::sqrt(disc);
    lo = (-B - s) / (2.0 * A);
    hi = (-B + s) / (2.0 * A);
  }
  // Behind the tip: (w0 + z·ez)·u ≤ 0.
  const double c0 = w0.dot(u), c1 = ez.dot(u);
  if (std::abs(c1) < 1e-15) {
    if (c0 > 0.0) return false;
  } else if (c1 > 0.0) {
    hi = std::min(hi, -c0 / c1);
  } else {
    lo = std::max(lo, -c0 / c1);
  }
  if (!(lo <= hi) || !std::isfinite(hi)) return false;
  *z_out = hi;
  return true;
}

}  // namespace

void AnatomyModel::BuildPieces() {
  const LateralGrid& grid = scan_.grid;
  const std::int64_t n_nodes = grid.size();
  const auto surface = [&](const char* label) -> const std::vector<float>* {
    const GeometricSurface* s = scan_.Find(label);
    return s == nullptr ? nullptr : &s->z;
  };
  const auto value = [](const std::vector<float>* v, std::int64_t n) {
    return v == nullptr ? kNaNf : (*v)[n];
  };
  // Occluders in A.
  std::vector<Occluder> occluders_A;
  for (const Occluder& o : options_.occluders) {
    Occluder a;
    a.tip = X_AM_ * o.tip;
    a.axis = (X_AM_.rotation() * o.axis).normalized();
    a.radius = o.radius;
    occluders_A.push_back(a);
  }
  const auto occluder_bottom = [&](std::int64_t n, float below) -> float {
    double deepest = -kInf;
    const double x = grid.X(n % grid.nx), y = grid.Y(n / grid.nx);
    for (const Occluder& o : occluders_A) {
      double z = 0.0;
      if (VerticalHit(o, x, y, &z)) deepest = std::max(deepest, z);
    }
    return deepest > static_cast<double>(below) ? static_cast<float>(deepest) : kNaNf;
  };

  struct Spec {
    Tissue label;
    bool top, bottom;
  };
  std::vector<Spec> specs;
  if (kind_ == EyeKind::kAnterior) {
    specs = {{Tissue::kAir, false, true},    {Tissue::kCornea, true, true},
             {Tissue::kAqueous, true, true}, {Tissue::kIris, true, true},
             {Tissue::kCapsule, true, true}, {Tissue::kLens, true, true},
             {Tissue::kCapsule, true, true}, {Tissue::kVitreous, true, true},
             {Tissue::kUnknown, true, false}};
  } else {
    specs = {{Tissue::kUnknown, false, true}, {Tissue::kLens, true, true},
             {Tissue::kVitreous, true, true}, {Tissue::kRetina, true, true},
             {Tissue::kChoroid, true, true},  {Tissue::kUnknown, true, false}};
  }
  const std::size_t n_pieces = specs.size();
  std::vector<std::vector<float>> tops(n_pieces, std::vector<float>(n_nodes, kNaNf));
  std::vector<std::vector<float>> bottoms(n_pieces, std::vector<float>(n_nodes, kNaNf));
  std::vector<bool> observed(n_nodes, false);
  const float ta = static_cast<float>(options_.anterior_capsule_thickness);
  const float tp = static_cast<float>(options_.posterior_capsule_thickness);
  const float iris_t = static_cast<float>(options_.hidden_iris_thickness);

  const auto set = [&](std::size_t piece, std::int64_t n, float top, float bottom) {
    if (!(top < bottom)) return;  // empty (or NaN)
    tops[piece][n] = top;
    bottoms[piece][n] = bottom;
  };
  // Whether column n's anterior capsule was opened (AnatomyOptions::capsulorhexis).
  const auto opened = [&](std::int64_t n, float z) {
    if (!options_.capsulorhexis) return false;
    const Eigen::Vector3d p_M =
        scan_.X_MA * Eigen::Vector3d(grid.X(n % grid.nx), grid.Y(n / grid.nx), z);
    return (p_M.head<2>() - options_.capsulorhexis->centre_M).norm() <=
           options_.capsulorhexis->radius;
  };
  if (kind_ == EyeKind::kAnterior) {
    const auto *ca = surface("cornea_anterior"), *cp = surface("cornea_posterior"),
               *ia = surface("iris_anterior"), *ip = surface("iris_posterior"),
               *la = surface("lens_anterior"), *lp = surface("lens_posterior");
    for (std::int64_t n = 0; n < n_nodes; ++n) {
      const float CA = value(ca, n), CP = value(cp, n), IA = value(ia, n), IP = value(ip, n),
                  LA = value(la, n), LP = value(lp, n), bottom = scan_.bottom[n];
      if (!scan_.in_view[n] || !std::isfinite(CA)) continue;  // not observed
      observed[n] = true;
      float unknown_from = CA;
      set(0, n, -kInff, CA);
      if (std::isfinite(CP)) {
        set(1, n, CA, CP);
        unknown_from = CP;
        if (std::isfinite(IA) && IA > CP) {
          set(2, n, CP, IA);
          const float iris_bottom = std::isfinite(IP) && IP > IA ? IP : IA + iris_t;
          set(3, n, IA, iris_bottom);
          unknown_from = iris_bottom;
        } else if (std::isfinite(LA) && LA > CP) {
          set(2, n, CP, LA);
          const float lens_top = opened(n, LA) ? LA : LA + ta;
          set(4, n, LA, lens_top);
          unknown_from = lens_top;
          if (std::isfinite(LP) && LP - tp > lens_top) {
            set(5, n, lens_top, LP - tp);
            set(6, n, LP - tp, LP);
            unknown_from = LP;
            if (std::isfinite(bottom) && bottom > LP) {
              set(7, n, LP, bottom);
              unknown_from = bottom;
            }
          }
        } else {
          const float tool_bottom = occluder_bottom(n, CP);
          if (std::isfinite(tool_bottom)) {
            set(2, n, CP, tool_bottom);
            unknown_from = tool_bottom;
          }
        }
      } else {
        // The endothelium is hidden: below the corneal surface nothing is known.
      }
      set(8, n, unknown_from, kInff);
    }
  } else {
    const auto *ilm = surface("ilm"), *rpe = surface("rpe"), *window = surface("window_top"),
               *lens = surface("lens_posterior");
    for (std::int64_t n = 0; n < n_nodes; ++n) {
      if (!scan_.in_view[n]) continue;
      observed[n] = true;
      const float I = value(ilm, n), R = value(rpe, n), bottom = scan_.bottom[n];
      // The view of the vitreous begins at the window's top (z_A = 0), or at a prior's
      // window_top; a prior's lens hangs from there down to its lens_posterior.
      const float W = std::isfinite(value(window, n)) ? value(window, n) : 0.0f;
      set(0, n, -kInff, W);
      float vitreous_from = W;
      if (const float L = value(lens, n); std::isfinite(L) && L > W) {
        set(1, n, W, L);
        vitreous_from = L;
      }
      float unknown_from = vitreous_from;
      if (std::isfinite(I) && I > vitreous_from) {
        set(2, n, vitreous_from, I);
        unknown_from = I;
        if (std::isfinite(R) && R > I) {
          set(3, n, I, R);
          unknown_from = R;
          if (std::isfinite(bottom) && bottom > R) {
            set(4, n, R, bottom);
            unknown_from = bottom;
          }
        }
      } else {
        const float tool_bottom = occluder_bottom(n, vitreous_from);
        if (std::isfinite(tool_bottom)) {
          set(2, n, vitreous_from, tool_bottom);
          unknown_from = tool_bottom;
        }
      }
      set(5, n, unknown_from, kInff);
    }
  }

  // Where the unknown begins jumps from column to column (a shadow's edge: from the top of the
  // window to the bottom of the scan within one node). Between two columns nothing was seen
  // that would say which one holds, so the unknown begins at the shallowest of each node's
  // neighbours: its distance field and the labels then both cover the whole gap, never
  // leaving a point that is labelled unknown but said to be outside it.
  {
    const std::size_t unknown_piece = n_pieces - 1;
    const std::vector<float> top = tops[unknown_piece];
    for (std::int64_t j = 0; j < grid.ny; ++j) {
      for (std::int64_t i = 0; i < grid.nx; ++i) {
        const std::int64_t n = grid.Index(i, j);
        if (std::isnan(top[n])) continue;
        float shallowest = top[n];
        for (std::int64_t b = std::max<std::int64_t>(0, j - 1); b <= std::min(grid.ny - 1, j + 1);
             ++b) {
          for (std::int64_t a = std::max<std::int64_t>(0, i - 1); a <= std::min(grid.nx - 1, i + 1);
               ++a) {
            const float t = top[grid.Index(a, b)];
            if (!std::isnan(t)) shallowest = std::min(shallowest, t);
          }
        }
        tops[unknown_piece][n] = shallowest;
      }
    }
  }
  // Exact within the largest margin and a millimetre more (what a report's least clearances
  // show): beyond that, a distance that stops within its tolerance short of the nearest point
  // changes no decision.
  HeightSlab::Options slab_options;
  slab_options.exact_within =
      *std::max_element(options_.margins.begin(), options_.margins.end()) + 1e-3;
  for (std::size_t k = 0; k < n_pieces; ++k) {
    Piece piece;
    piece.label = specs[k].label;
    piece.present.assign(n_nodes, false);
    bool any = false;
    for (std::int64_t n = 0; n < n_nodes; ++n) {
      piece.present[n] = !std::isnan(tops[k][n]);
      any = any || piece.present[n];
    }
    if (!any) continue;
    piece.solid = HeightSlab(grid, piece.present, specs[k].top ? tops[k] : std::vector<float>{},
                             specs[k].bottom ? bottoms[k] : std::vector<float>{}, slab_options);
    piece.raw_top = std::move(tops[k]);
    piece.raw_bottom = std::move(bottoms[k]);
    pieces_.push_back(std::move(piece));
  }
  // What the scan did not observe laterally (and everything beyond its grid).
  {
    Piece outside;
    outside.label = Tissue::kUnknown;
    outside.outside = true;
    outside.present.resize(n_nodes);
    bool any_observed = false;
    for (std::int64_t n = 0; n < n_nodes; ++n) {
      outside.present[n] = !observed[n];
      any_observed = any_observed || observed[n];
    }
    if (!any_observed) throw std::invalid_argument("anatomy model: the scan observed nothing");
    HeightSlab::Options beyond = slab_options;
    beyond.beyond_present = true;
    outside.solid = HeightSlab(grid, outside.present, {}, {}, beyond);
    pieces_.push_back(std::move(outside));
  }
  for (std::size_t k = 0; k < pieces_.size(); ++k) {
    pieces_of_[static_cast<int>(pieces_[k].label)].push_back(static_cast<int>(k));
  }
}

std::vector<Tissue> AnatomyModel::labels() const {
  std::vector<Tissue> out;
  for (Tissue t : kAllTissues) {
    if (!pieces_of_[static_cast<int>(t)].empty()) out.push_back(t);
  }
  return out;
}

void AnatomyModel::Repose(const RigidTransform& X_MnewM) {
  X_M_scan_ = X_MnewM * X_M_scan_;
  X_AM_ = (X_M_scan_ * scan_.X_MA).inverse();
}

namespace {
// Distance from p to an axis-aligned box (0 inside): a lower bound of the distance to anything
// inside it.
double BoxDistance(const Eigen::Vector3d& p, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  const Eigen::Vector3d d = (lo - p).cwiseMax(p - hi).cwiseMax(0.0);
  return d.norm();
}
}  // namespace

LabelDistance AnatomyModel::SignedDistance(Tissue label, const Eigen::Vector3d& p_M,
                                           double exact_within) const {
  const Eigen::Vector3d p_A = X_AM_ * p_M;
  LabelDistance out;
  out.distance = kInf;
  for (int k : pieces_of_[static_cast<int>(label)]) {
    const Piece& piece = pieces_[k];
    if (!piece.outside &&
        BoxDistance(p_A, piece.solid.box_min(), piece.solid.box_max()) >= out.distance)
      continue;
    Eigen::Vector3d g;
    const double d = piece.solid.SignedDistance(
        p_A, &g,
        exact_within < 0.0 ? piece.solid.options().exact_within
                           : std::min(exact_within, piece.solid.options().exact_within));
    if (d < out.distance) {
      out.distance = d;
      out.gradient_M = g;
    }
  }
  // Gradients are directions: rotate from A to M.
  out.gradient_M = X_AM_.rotation().transpose() * out.gradient_M;
  return out;
}

void AnatomyModel::SignedDistances(const Eigen::Vector3d& p_M,
                                   std::array<LabelDistance, kNumTissues>* out) const {
  for (Tissue t : kAllTissues) (*out)[static_cast<int>(t)] = SignedDistance(t, p_M);
}

double AnatomyModel::MarginDistance(const Eigen::Vector3d& p_M, TissueSet labels, Tissue* nearest,
                                    Eigen::Vector3d* gradient_M) const {
  const Eigen::Vector3d p_A = X_AM_ * p_M;
  double best = kInf;
  Tissue best_label = Tissue::kUnknown;
  Eigen::Vector3d best_g = Eigen::Vector3d::Zero();
  for (std::size_t k = 0; k < pieces_.size(); ++k) {
    const Piece& piece = pieces_[k];
    if (!labels.contains(piece.label)) continue;
    const double margin = options_.margins[static_cast<int>(piece.label)];
    if (!piece.outside &&
        BoxDistance(p_A, piece.solid.box_min(), piece.solid.box_max()) - margin >= best)
      continue;
    Eigen::Vector3d g;
    // Exact near the margin; farther out (where only the value is asked for) it may stop within
    // a tenth of the excess, which the searches' √3 Lipschitz steps absorb. With the gradient
    // (for an optimizer, which needs the value smooth: a search stopped within its tolerance is
    // not) exact within the slab's own reach, a millimetre past the largest margin.
    const double d = gradient_M != nullptr
                         ? piece.solid.SignedDistance(p_A, &g) - margin
                         : piece.solid.SignedDistance(p_A, nullptr, margin) - margin;
    if (d < best) {
      best = d;
      best_label = piece.label;
      if (gradient_M != nullptr) best_g = g;
    }
  }
  if (nearest != nullptr) *nearest = best_label;
  if (gradient_M != nullptr) {
    *gradient_M = X_AM_.rotation().transpose() * best_g;
  }
  return best;
}

Tissue AnatomyModel::LabelAt(const Eigen::Vector3d& p_M) const {
  const Eigen::Vector3d p_A = X_AM_ * p_M;
  const LateralGrid& grid = scan_.grid;
  const double u = (p_A.x() - grid.x0) / grid.dx, v = (p_A.y() - grid.y0) / grid.dy;
  const std::int64_t i = std::llround(u), j = std::llround(v);
  if (!(u > -0.5 && v > -0.5) || i >= grid.nx || j >= grid.ny || i < 0 || j < 0) {
    return Tissue::kUnknown;
  }
  const std::int64_t n = grid.Index(i, j);
  Tissue best = Tissue::kUnknown;
  int best_priority = -1;
  for (const Piece& piece : pieces_) {
    if (piece.outside || !piece.present[n]) continue;
    const double top = piece.solid.Top(p_A.x(), p_A.y());
    const double bottom = piece.solid.Bottom(p_A.x(), p_A.y());
    if (p_A.z() >= top && p_A.z() < bottom && VoxelPriority(piece.label) > best_priority) {
      best = piece.label;
      best_priority = VoxelPriority(piece.label);
    }
  }
  return best;
}

float AnatomyModel::EncodeLabel(Tissue t, bool occupied) {
  const float code = 1.0f + 0.125f * static_cast<float>(static_cast<int>(t));
  return occupied ? code : -code;
}

Tissue AnatomyModel::DecodeLabel(float log_odds) {
  const int code = static_cast<int>(std::lround((std::abs(log_odds) - 1.0f) / 0.125f));
  return code >= 0 && code < kNumTissues ? static_cast<Tissue>(code) : Tissue::kUnknown;
}

void AnatomyModel::BuildOctree() {
  auto tree = std::make_shared<LabelTree>(options_.resolution);
  const LateralGrid& grid = scan_.grid;
  const Eigen::Matrix3d R_AM = scan_.X_MA.rotation().transpose();
  const Eigen::Vector3d p_AM = -(R_AM * scan_.X_MA.translation());
  const double x_last = grid.X(grid.nx - 1), y_last = grid.Y(grid.ny - 1);
  const double hx = 0.5 * grid.dx, hy = 0.5 * grid.dy;
  const Eigen::Vector3d abs_row0 = R_AM.row(0).cwiseAbs(), abs_row1 = R_AM.row(1).cwiseAbs(),
                        abs_row2 = R_AM.row(2).cwiseAbs();

  // Classify the cube of half-size h at centre c (scan M): the label covering all of it, or
  // (mixed) the highest-priority label it touches. Only the pieces in `candidates` (those
  // its parent touched; bit 31: the outside) can touch it; `touched` receives those that do.
  constexpr std::uint32_t kOutsideBit = 1u << 31;
  // The cube's half extents along A's axes per unit half-size.
  const Eigen::Vector3d extent_per_h(abs_row0.sum(), abs_row1.sum(), abs_row2.sum());
  const auto classify = [&](const Eigen::Vector3d& c, double h, std::uint32_t candidates,
                            Tissue* label, std::uint32_t* touched) -> bool {
    *touched = 0;
    // Shrunk by 1 nm, so that a cell whose face lies exactly on a boundary (the key grid and
    // the scan's grid often align) is not taken to straddle it by rounding.
    constexpr double kEps = 1e-9;
    const Eigen::Vector3d e = h * extent_per_h - Eigen::Vector3d::Constant(kEps);
    const double x0 = c.x() - e.x(), x1 = c.x() + e.x(), y0 = c.y() - e.y(), y1 = c.y() + e.y();
    const double z0 = c.z() - e.z(), z1 = c.z() + e.z();
    // Beyond the grid (by more than half a node) counts as the unobserved outside.
    const bool beyond =
        x0 < grid.x0 - hx || x1 > x_last + hx || y0 < grid.y0 - hy || y1 > y_last + hy;
    const bool all_beyond =
        x1 < grid.x0 - hx || x0 > x_last + hx || y1 < grid.y0 - hy || y0 > y_last + hy;
    if (all_beyond) {
      *label = Tissue::kUnknown;
      *touched = kOutsideBit;
      return true;
    }
    const std::int64_t i0 = std::clamp<std::int64_t>(
        static_cast<std::int64_t>(std::floor((x0 - grid.x0) / grid.dx)), 0, grid.nx - 1);
    const std::int64_t i1 = std::clamp<std::int64_t>(
        static_cast<std::int64_t>(std::ceil((x1 - grid.x0) / grid.dx)), 0, grid.nx - 1);
    const std::int64_t j0 = std::clamp<std::int64_t>(
        static_cast<std::int64_t>(std::floor((y0 - grid.y0) / grid.dy)), 0, grid.ny - 1);
    const std::int64_t j1 = std::clamp<std::int64_t>(
        static_cast<std::int64_t>(std::ceil((y1 - grid.y0) / grid.dy)), 0, grid.ny - 1);
    int best_priority = -1;
    Tissue best = Tissue::kUnknown;
    int touching = 0;
    Tissue first_touch = Tissue::kUnknown;
    bool all_same = true;
    const auto touch = [&](Tissue t) {
      if (touching == 0)
        first_touch = t;
      else if (t != first_touch)
        all_same = false;
      ++touching;
      if (VoxelPriority(t) > best_priority) {
        best_priority = VoxelPriority(t);
        best = t;
      }
    };
    if (candidates & kOutsideBit) {
      const Piece& outside = pieces_.back();
      bool outside_touch = beyond;
      bool outside_all = true;
      for (std::int64_t j = j0; j <= j1; ++j) {
        for (std::int64_t i = i0; i <= i1; ++i) {
          const bool in = outside.present[grid.Index(i, j)];
          outside_touch = outside_touch || in;
          outside_all = outside_all && in;
        }
      }
      if (outside_all) {
        *label = Tissue::kUnknown;
        *touched = kOutsideBit;
        return true;
      }
      if (outside_touch) {
        touch(Tissue::kUnknown);
        *touched |= kOutsideBit;
      }
    }
    for (std::size_t k = 0; k + 1 < pieces_.size(); ++k) {
      if (!(candidates & (1u << k))) continue;
      const Piece& piece = pieces_[k];
      if (piece.solid.box_max().z() < z0 || piece.solid.box_min().z() > z1) continue;
      bool overlap = false, cover = !beyond;
      for (std::int64_t j = j0; j <= j1 && (cover || !overlap); ++j) {
        for (std::int64_t i = i0; i <= i1; ++i) {
          const std::int64_t n = grid.Index(i, j);
          const float top = piece.raw_top[n], bottom = piece.raw_bottom[n];
          if (std::isnan(top)) {
            cover = false;
            continue;
          }
          if (top < z1 && bottom > z0) overlap = true;
          if (!(top <= z0 && bottom >= z1)) cover = false;
        }
      }
      if (cover) {
        *label = piece.label;
        *touched = 1u << k;
        return true;
      }
      if (overlap) {
        touch(piece.label);
        *touched |= 1u << k;
      }
    }
    *label = best;
    return touching > 0 && all_same;
  };

  // The scanned slab in A: the grid's footprint between the shallowest surface and the deepest
  // sample. Full resolution is spent only within 1 mm of it; farther out (the air above a
  // cornea, the field of view's edges extended up and down) cells stop at ≥ 0.3 mm, where a
  // cell straddling two labels takes the higher-priority one (so unknown wins over air: never
  // optimistic); beyond 50 mm from it everything is unknown.
  double slab_top = 0.0, slab_bottom = 0.0;
  {
    float lo = std::numeric_limits<float>::infinity(), hi = -lo;
    for (const GeometricSurface& s : scan_.surfaces) {
      for (float z : s.z) {
        if (std::isfinite(z)) lo = std::min(lo, z);
      }
    }
    for (float z : scan_.bottom) {
      if (std::isfinite(z)) hi = std::max(hi, z);
    }
    slab_top = std::isfinite(lo) ? std::min(0.0, static_cast<double>(lo)) : 0.0;
    slab_bottom = std::isfinite(hi) ? static_cast<double>(hi) : slab_top;
  }
  const Eigen::Vector3d slab_lo(grid.x0 - hx, grid.y0 - hy, slab_top);
  const Eigen::Vector3d slab_hi(x_last + hx, y_last + hy, slab_bottom);
  const unsigned max_depth = tree->getTreeDepth();
  unsigned coarse_depth = max_depth;
  while (coarse_depth > 0 && tree->getNodeSize(coarse_depth) < 0.3e-3) --coarse_depth;
  const auto slab_distance = [&](const Eigen::Vector3d& c, double h) {
    const Eigen::Vector3d e = h * extent_per_h;
    const Eigen::Vector3d gap = (slab_lo - (c + e)).cwiseMax((c - e) - slab_hi).cwiseMax(0.0);
    return gap.norm();
  };
  // Child i's offset from its parent's centre, per unit half-size, in M and in A.
  std::array<Eigen::Vector3d, 8> child_M, child_A;
  for (unsigned i = 0; i < 8; ++i) {
    child_M[i] = Eigen::Vector3d((i & 1) ? 0.5 : -0.5, (i & 2) ? 0.5 : -0.5, (i & 4) ? 0.5 : -0.5);
    child_A[i] = R_AM * child_M[i];
  }

  // A cell's classification: final (a leaf: homogeneous, at its depth limit, or far) or mixed.
  struct Cell {
    Eigen::Vector3d c;    // centre in the scan's M
    Eigen::Vector3d c_A;  // and in A
    bool final = false;
    Tissue label = Tissue::kUnknown;
    std::uint32_t touched = 0;
  };
  const auto evaluate = [&](const Eigen::Vector3d& c, const Eigen::Vector3d& c_A, double h,
                            unsigned depth, std::uint32_t candidates) {
    Cell cell;
    cell.c = c;
    cell.c_A = c_A;
    const double gap = slab_distance(c_A, h);
    if (gap > 50e-3) {
      cell.final = true;
      return cell;
    }
    const bool homogeneous = classify(c_A, h, candidates, &cell.label, &cell.touched);
    cell.final = homogeneous || depth >= (gap > 1e-3 ? coarse_depth : max_depth);
    return cell;
  };
  const TissueSet occupied = options_.occupied;
  const auto value_of = [&](Tissue t) { return EncodeLabel(t, occupied.contains(t)); };
  // Children are classified before any is created: eight equal leaves make this node a leaf
  // with no allocation at all (a pruned tree by construction). Nodes are created through
  // `factory`: a LabelTree whose only role is to allocate (and count) nodes, so that threads
  // can grow disjoint subtrees of `tree` at once. Mixed cells at depth `split` become tasks
  // when `tasks` is non-null.
  constexpr unsigned kSplitDepth = 9;
  struct Task {
    octomap::OcTreeNode* node;
    Cell cell;
    double h;
    unsigned depth;
  };
  const auto recurse = [&](auto&& self, LabelTree& factory, octomap::OcTreeNode* node,
                           const Cell& cell, double h, unsigned depth,
                           std::vector<Task>* tasks) -> void {
    if (tasks != nullptr && depth == kSplitDepth) {
      tasks->push_back({node, cell, h, depth});
      return;
    }
    std::array<Cell, 8> children;
    bool same = true;
    for (unsigned i = 0; i < 8; ++i) {
      children[i] = evaluate(cell.c + h * child_M[i], cell.c_A + h * child_A[i], 0.5 * h, depth + 1,
                             cell.touched);
      same = same && children[i].final && children[i].label == children[0].label;
    }
    if (same) {
      node->setLogOdds(value_of(children[0].label));
      return;
    }
    for (unsigned i = 0; i < 8; ++i) {
      octomap::OcTreeNode* child = factory.createNodeChild(node, i);
      if (children[i].final) {
        child->setLogOdds(value_of(children[i].label));
      } else {
        self(self, factory, child, children[i], 0.5 * h, depth + 1, tasks);
      }
    }
    if (tasks == nullptr) {
      // Mixed children that all came out as one leaf value make one leaf.
      float first = 0.0f;
      bool equal = true;
      for (unsigned i = 0; i < 8 && equal; ++i) {
        const octomap::OcTreeNode* child = factory.getNodeChild(node, i);
        if (i == 0) first = child->getLogOdds();
        equal = !factory.nodeHasChildren(child) && child->getLogOdds() == first;
      }
      if (equal) {
        factory.pruneNode(node);
      } else {
        node->setLogOdds(node->getMaxChildLogOdds());
      }
    }
  };
  // The same pruning and inner values, bottom-up over the levels above the split, once the
  // tasks are done.
  const auto finish = [&](auto&& self, octomap::OcTreeNode* node, unsigned depth) -> void {
    if (depth >= kSplitDepth || !tree->nodeHasChildren(node)) return;
    float first = 0.0f;
    bool equal = true;
    for (unsigned i = 0; i < 8; ++i) {
      octomap::OcTreeNode* child = tree->getNodeChild(node, i);
      self(self, child, depth + 1);
      if (i == 0) first = child->getLogOdds();
      equal = equal && !tree->nodeHasChildren(child) && child->getLogOdds() == first;
    }
    if (equal) {
      tree->pruneNode(node);
    } else {
      node->setLogOdds(node->getMaxChildLogOdds());
    }
  };
  const double root_half = tree->getNodeSize(0) * 0.5;
  // octomap's root is centred on the origin of its key space (coordinate 0).
  const Cell root = evaluate(Eigen::Vector3d::Zero(), p_AM, root_half, 0, ~0u);
  octomap::OcTreeNode* root_node = tree->EnsureRoot();
  if (root.final) {
    root_node->setLogOdds(value_of(root.label));
  } else {
    std::vector<Task> tasks;
    recurse(recurse, *tree, root_node, root, root_half, 0, &tasks);
    // The subtrees below the split are disjoint: grow them on all cores, each through its own
    // node factory, then count their nodes into the tree. The result does not depend on the
    // number of threads.
    const unsigned n_threads =
        std::max(1u, std::min<unsigned>(std::thread::hardware_concurrency(),
                                        static_cast<unsigned>(tasks.size())));
    std::vector<std::unique_ptr<LabelTree>> factories;
    for (unsigned t = 0; t < n_threads; ++t) {
      factories.push_back(std::make_unique<LabelTree>(options_.resolution));
      factories.back()->StartFactory();
    }
    std::atomic<std::size_t> next{0};
    const auto work = [&](unsigned t) {
      for (std::size_t k = next++; k < tasks.size(); k = next++) {
        const Task& task = tasks[k];
        recurse(recurse, *factories[t], task.node, task.cell, task.h, task.depth, nullptr);
      }
    };
    std::vector<std::thread> threads;
    for (unsigned t = 1; t < n_threads; ++t) threads.emplace_back(work, t);
    work(0);
    for (std::thread& th : threads) th.join();
    for (const auto& f : factories) tree->AddNodes(*f);
    finish(finish, root_node, 0);
  }
  octree_ = std::move(tree);
}

std::size_t AnatomyModel::octree_leaf_count() const {
  return octree_ ? octree_->getNumLeafNodes() : 0;
}

std::size_t AnatomyModel::octree_memory_bytes() const {
  return octree_ ? octree_->memoryUsage() : 0;
}

AnatomyModel BuildAnatomy(const AnatomyInput& input, const AnatomyOptions& options) {
  if (input.volume == nullptr) throw std::invalid_argument("BuildAnatomy: no volume");
  const GeometricScan scan = CorrectOptics(input.surfaces, *input.volume, input.kind, input.media);
  return AnatomyModel(scan, input.kind, options);
}

}  // namespace sclera
