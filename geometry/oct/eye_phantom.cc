#include "geometry/oct/eye_phantom.h"
#include "geometry/math/parallel.h"
#include "geometry/math/refraction.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <complex>
#include <limits>
#include <memory>
#include <mutex>
#include <numbers>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>

namespace sclera {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kMm = 1e-3;
constexpr double kUm = 1e-6;

// ---------------------------------------------------------------------------------------------
// Anatomy. Pig-eye dimensions, approximately, from:
//  [S11] Sanchez I, Martin R, Ussa F, Fernandez-Bueno I. The parameters of the porcine eyeball.
//        Graefes Arch Clin Exp Ophthalmol 2011;249:475-482 (axial length ≈ 24 mm, central
//        corneal thickness ≈ 0.9 mm, anterior chamber ≈ 2.5–3 mm, lens thickness ≈ 7–7.5 mm).
//  [G03] Gloesmann M, Hermann B, Schubert C, et al. Histologic correlation of pig retina radial
//        stratification with ultrahigh-resolution optical coherence tomography. Invest
//        Ophthalmol Vis Sci 2003;44:1696-1703 (retinal layers as OCT sees them, ILM to RPE
//        ≈ 200–250 µm near the visual streak).
//  [P]   Values commonly reported for porcine eyes rather than one source: corneal radius
//        ≈ 8–9 mm, lens diameter ≈ 10–11 mm, choroid ≈ 0.1–0.2 mm, posterior sclera ≈ 1 mm.
// Capsule thicknesses follow the usual anterior ≫ posterior relation (tens of µm vs ≈ 10 µm).
// ---------------------------------------------------------------------------------------------

// A spherical cap used as a height field z(x, y) over a disk: the upper (beam-facing, convex)
// or lower (bowl) half of a sphere.
struct SphereCap {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  double radius = 1.0;
  bool upper = true;        // z = c_z − √(R² − r²) (dome toward the beam) or c_z + √(…)
  double aperture = 1e300;  // defined where the lateral distance from the centre ≤ aperture

  [[nodiscard]] double Z(double x, double y) const {
    const double dx = x - centre.x(), dy = y - centre.y();
    const double r2 = dx * dx + dy * dy;
    if (r2 > aperture * aperture || r2 >= radius * radius) return kNaN;
    const double h = std::sqrt(radius * radius - r2);
    return upper ? centre.z() - h : centre.z() + h;
  }
  // Outward normal of the sphere at p (pointing away from the centre).
  [[nodiscard]] Eigen::Vector3d Normal(const Eigen::Vector3d& p) const {
    return (p - centre).normalized();
  }
};

// Tissue regions. Each has a backscatter (dB relative to the scanner's reference), an
// intensity attenuation coefficient [1/m] and a group index (through OcularMedia).
enum Tissue : int {
  kAir,
  kCorneaEpithelium,
  kCornea,
  kEndothelium,
  kAqueous,
  kIris,
  kCapsuleAnterior,
  kLensCortex,
  kLensNucleus,
  kCapsulePosterior,
  kVitreous,
  kNfl,
  kGcl,
  kIpl,
  kInl,
  kOpl,
  kOnl,
  kElm,
  kInnerSeg,
  kEllipsoid,
  kOuterSeg,
  kRpe,
  kChoroid,
  kSclera,
  kOrbit,
  kNumTissues
};

struct TissueOptics {
  double backscatter_db;
  double attenuation;  // intensity, 1/m
};

// Relative backscatter and attenuation as OCT of these tissues shows them ([G03] for the retina's
// bright/dark banding: NFL, IPL, OPL, ELM, ellipsoid zone and RPE bright; GCL, INL, ONL dark).
constexpr TissueOptics kOptics[kNumTissues] = {
    {-80, 0.0},     // air
    {-4, 1.0e3},    // corneal epithelium (bright band at the surface)
    {-20, 0.6e3},   // stroma
    {-10, 1.0e3},   // endothelium/Descemet
    {-60, 0.05e3},  // aqueous
    {-6, 30e3},     // iris (pigmented: bright front, strong shadow)
    {-8, 1.0e3},    // anterior capsule
    {-34, 0.15e3},  // lens cortex
    {-28, 0.3e3},   // lens nucleus
    {-10, 1.0e3},   // posterior capsule
    {-55, 0.05e3},  // vitreous
    {-6, 3.0e3},    // NFL
    {-22, 2.0e3},   // GCL
    {-12, 2.0e3},   // IPL
    {-26, 2.0e3},   // INL
    {-13, 2.0e3},   // OPL
    {-30, 1.5e3},   // ONL
    {-16, 2.0e3},   // ELM
    {-24, 2.0e3},   // inner segments
    {-7, 3.0e3},    // ellipsoid zone
    {-22, 3.0e3},   // outer segments
    {-3, 15e3},     // RPE
    {-12, 8e3},     // choroid
    {-16, 4e3},     // sclera
    {-40, 4e3},     // orbit
};

// Smooth seeded random field over the lateral plane: a few low-frequency cosines.
struct SmoothField {
  std::array<Eigen::Vector4d, 6> terms;  // (kx, ky, phase, amplitude)
  SmoothField() = default;
  SmoothField(std::mt19937_64& rng, double wavelength, double amplitude) {
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (auto& t : terms) {
      const double angle = 2 * std::numbers::pi * u(rng);
      const double k = 2 * std::numbers::pi / (wavelength * (0.6 + 0.8 * u(rng)));
      t = {k * std::cos(angle), k * std::sin(angle), 2 * std::numbers::pi * u(rng),
           amplitude * (0.5 + u(rng)) / 3.0};
    }
  }
  [[nodiscard]] double operator()(double x, double y) const {
    double v = 0.0;
    for (const auto& t : terms) v += t[3] * std::cos(t[0] * x + t[1] * y + t[2]);
    return v;
  }
};

// What a vertical line at (x, y) meets: tissues from their top z downward, and the z of each
// labelled surface (SurfaceLabels order; NaN where absent).
struct ColumnProfile {
  double x = kNaN, y = kNaN;
  std::vector<std::pair<double, Tissue>> tops;  // ascending z; the first entry starts at −∞
  std::array<double, 6> surface_z{};

  void Start(Tissue t) {
    hint = 0;
    tops.clear();
    tops.emplace_back(-std::numeric_limits<double>::infinity(), t);
  }
  // Appends a tissue starting at z (kept monotonic: a top never lies above the previous one).
  void Add(double z, Tissue t) {
    if (std::isnan(z)) return;
    tops.emplace_back(std::max(z, tops.back().first), t);
  }
  // Rays go down the column, so the search starts where the last one ended.
  [[nodiscard]] Tissue At(double z) const {
    std::size_t i = std::min(hint, tops.size() - 1);
    while (i > 0 && z < tops[i].first) --i;
    while (i + 1 < tops.size() && z >= tops[i + 1].first) ++i;
    hint = i;
    return tops[i].second;
  }
  mutable std::size_t hint = 0;
};

// The anatomy as height fields in M (z down, sample 0 at z = 0) and a region label per point.
class Anatomy {
 public:
  virtual ~Anatomy() = default;
  // The tissues along the vertical line at (x, y).
  virtual void Profile(double x, double y, ColumnProfile* out) const = 0;
  [[nodiscard]] Tissue LabelAt(const Eigen::Vector3d& p) const {
    ColumnProfile c;
    Profile(p.x(), p.y(), &c);
    return c.At(p.z());
  }
  // Geometric z of labelled surface `index` (SurfaceLabels order) at (x, y); NaN where absent.
  [[nodiscard]] double SurfaceZ(int index, double x, double y) const {
    ColumnProfile c;
    Profile(x, y, &c);
    return c.surface_z[index];
  }
  // Refracting surfaces (crossed in order by a ray from above): cap and index after it.
  [[nodiscard]] virtual int RefractingSurfaceCount() const { return 0; }
  [[nodiscard]] virtual const SphereCap& RefractingSurface(int) const {
    throw std::logic_error("no refracting surface");
  }
  // Labels (of the surfaces that hide what lies beneath them when crossed): iris.
  [[nodiscard]] virtual bool Hides(Tissue) const { return false; }
};

class AnteriorAnatomy final : public Anatomy {
 public:
  AnteriorAnatomy(std::mt19937_64& rng, bool randomize) {
    std::normal_distribution<double> n(0.0, 1.0);
    const auto vary = [&](double value, double relative) {
      return randomize ? value * (1.0 + relative * std::clamp(n(rng), -2.0, 2.0)) : value;
    };
    const double apex = vary(0.8 * kMm, 0.2);
    const Eigen::Vector2d centre = randomize
                                       ? Eigen::Vector2d(0.4 * kMm * std::clamp(n(rng), -2.0, 2.0),
                                                         0.4 * kMm * std::clamp(n(rng), -2.0, 2.0))
                                       : Eigen::Vector2d::Zero();
    cct_ = vary(0.9 * kMm, 0.06);  // [S11]
    epithelium_ = vary(60 * kUm, 0.1);
    endothelium_ = 15 * kUm;
    const double r_ca = vary(8.3 * kMm, 0.04);  // [P]
    const double r_cp = vary(7.5 * kMm, 0.04);
    const double acd = vary(2.6 * kMm, 0.08);             // endothelium to the lens pole [S11]
    const double lens_thickness = vary(7.4 * kMm, 0.04);  // [S11]
    const double r_la = vary(8.0 * kMm, 0.06);
    const double r_lp = vary(5.6 * kMm, 0.05);
    pupil_radius_ = vary(3.2 * kMm, 0.1);  // dilated for surgery
    iris_thickness_ = vary(0.45 * kMm, 0.1);
    capsule_anterior_ = vary(40 * kUm, 0.15);
    capsule_posterior_ = vary(12 * kUm, 0.15);
    nucleus_fraction_ = 0.55;

    cornea_anterior_ = {{centre.x(), centre.y(), apex + r_ca}, r_ca, true};
    cornea_posterior_ = {{centre.x(), centre.y(), apex + cct_ + r_cp}, r_cp, true};
    const double lens_pole = apex + cct_ + acd;
    lens_anterior_ = {{centre.x(), centre.y(), lens_pole + r_la}, r_la, true};
    lens_posterior_ = {{centre.x(), centre.y(), lens_pole + lens_thickness - r_lp}, r_lp, false};
    // Lens equator: where the two caps meet.
    lens_radius_ = 0.0;
    for (double r = 0.0; r < std::min(r_la, r_lp); r += 1 * kUm) {
      const double za = lens_anterior_.Z(centre.x() + r, centre.y());
      const double zp = lens_posterior_.Z(centre.x() + r, centre.y());
      if (!(zp > za)) break;
      lens_radius_ = r;
    }
    lens_anterior_.aperture = lens_posterior_.aperture = lens_radius_;
    centre_ = centre;
    // The iris rests on the lens at the pupil margin and rises gently toward its root.
    iris_base_ = lens_anterior_.Z(centre.x() + pupil_radius_, centre.y()) - 20 * kUm;
    iris_slope_ = vary(0.08, 0.3);
    surface_wobble_ = SmoothField(rng, 4 * kMm, randomize ? 15 * kUm : 0.0);
  }

  void Profile(double x, double y, ColumnProfile* c) const override {
    c->x = x;
    c->y = y;
    c->surface_z.fill(kNaN);
    c->Start(kAir);
    const double zca = cornea_anterior_.Z(x, y), zcp = cornea_posterior_.Z(x, y);
    if (std::isnan(zca) || std::isnan(zcp)) return;
    c->surface_z[0] = zca;
    c->surface_z[1] = zcp;
    c->Add(zca, kCorneaEpithelium);
    c->Add(zca + epithelium_, kCornea);
    c->Add(zcp - endothelium_, kEndothelium);
    c->Add(zcp, kAqueous);
    const double r = std::hypot(x - centre_.x(), y - centre_.y());
    double zia, zip;
    if (IrisAt(x, y, r, zcp, &zia, &zip)) {
      c->surface_z[2] = zia;
      c->surface_z[3] = zip;
      c->Add(zia, kIris);
      c->Add(zip, kAqueous);
    }
    const double zla = lens_anterior_.Z(x, y), zlp = lens_posterior_.Z(x, y);
    if (!std::isnan(zla) && !std::isnan(zlp)) {
      c->surface_z[4] = zla;
      c->surface_z[5] = zlp;
      c->Add(zla, kCapsuleAnterior);
      c->Add(zla + capsule_anterior_, kLensCortex);
      // The nucleus: an ellipsoid of `nucleus_fraction_` of the lens' half-axes.
      const double rr = r / (nucleus_fraction_ * lens_radius_);
      if (rr < 1.0) {
        const double mid = 0.5 * (zla + zlp);
        const double half = nucleus_fraction_ * 0.5 * (zlp - zla) * std::sqrt(1.0 - rr * rr);
        c->Add(mid - half, kLensNucleus);
        c->Add(mid + half, kLensCortex);
      }
      c->Add(zlp - capsule_posterior_, kCapsulePosterior);
      c->Add(zlp, kVitreous);
    } else {
      c->Add(lens_posterior_.centre.z(), kVitreous);
    }
  }

  int RefractingSurfaceCount() const override { return 2; }
  const SphereCap& RefractingSurface(int i) const override {
    return i == 0 ? cornea_anterior_ : cornea_posterior_;
  }
  bool Hides(Tissue t) const override { return t == kIris; }

 private:
  bool IrisAt(double x, double y, double r, double zcp, double* zia, double* zip) const {
    if (r < pupil_radius_) return false;
    *zip = iris_base_ - iris_slope_ * (r - pupil_radius_) + surface_wobble_(x, y);
    const double taper = std::min(1.0, 0.6 + 0.4 * (r - pupil_radius_) / (1.0 * kMm));
    *zia = *zip - iris_thickness_ * taper;
    // The iris ends where it meets the cornea (the chamber angle).
    if (std::isnan(zcp)) return false;
    *zia = std::max(*zia, zcp + 30 * kUm);
    return *zip > *zia + 20 * kUm;
  }

  SphereCap cornea_anterior_, cornea_posterior_, lens_anterior_, lens_posterior_;
  Eigen::Vector2d centre_;
  double cct_, epithelium_, endothelium_, pupil_radius_, iris_thickness_, capsule_anterior_,
      capsule_posterior_, nucleus_fraction_, lens_radius_, iris_base_, iris_slope_;
  SmoothField surface_wobble_;
};

// Retinal layers below the ILM, in order, with nominal thicknesses [G03].
struct Layer {
  Tissue tissue;
  double thickness;
};
constexpr std::array<Layer, 10> kRetina = {{{kNfl, 30 * kUm},
                                            {kGcl, 20 * kUm},
                                            {kIpl, 35 * kUm},
                                            {kInl, 30 * kUm},
                                            {kOpl, 20 * kUm},
                                            {kOnl, 45 * kUm},
                                            {kElm, 6 * kUm},
                                            {kInnerSeg, 20 * kUm},
                                            {kEllipsoid, 12 * kUm},
                                            {kOuterSeg, 25 * kUm}}};

class PosteriorAnatomy final : public Anatomy {
 public:
  PosteriorAnatomy(std::mt19937_64& rng, bool randomize, double depth_range) {
    std::normal_distribution<double> n(0.0, 1.0);
    const auto vary = [&](double value, double relative) {
      return randomize ? value * (1.0 + relative * std::clamp(n(rng), -2.0, 2.0)) : value;
    };
    const double fundus_radius = vary(12 * kMm, 0.05);  // half the axial length [S11]
    const double ilm_depth = vary(0.42 * depth_range, 0.08);
    const Eigen::Vector2d c = randomize ? Eigen::Vector2d(0.5 * kMm * std::clamp(n(rng), -2.0, 2.0),
                                                          0.5 * kMm * std::clamp(n(rng), -2.0, 2.0))
                                        : Eigen::Vector2d::Zero();
    ilm_ = {{c.x(), c.y(), ilm_depth - fundus_radius}, fundus_radius, false};
    thickness_scale_ = vary(1.0, 0.08);
    rpe_ = vary(15 * kUm, 0.1);
    choroid_ = vary(150 * kUm, 0.15);  // [P]
    sclera_ = vary(900 * kUm, 0.1);    // [P]
    thickness_field_ = SmoothField(rng, 3 * kMm, randomize ? 0.12 : 0.0);
    ilm_wobble_ = SmoothField(rng, 2.5 * kMm, randomize ? 20 * kUm : 0.0);
  }

  // Depths below the ILM of each layer's bottom at (x, y).
  double Scale(double x, double y) const {
    return thickness_scale_ * (1.0 + thickness_field_(x, y));
  }

  double Ilm(double x, double y) const {
    const double z = ilm_.Z(x, y);
    return std::isnan(z) ? z : z + ilm_wobble_(x, y);
  }

  void Profile(double x, double y, ColumnProfile* c) const override {
    c->x = x;
    c->y = y;
    c->surface_z.fill(kNaN);
    c->Start(kVitreous);
    const double zi = Ilm(x, y);
    if (std::isnan(zi)) return;
    c->surface_z[0] = zi;
    const double scale = Scale(x, y);
    double z = zi;
    for (const Layer& layer : kRetina) {
      c->Add(z, layer.tissue);
      z += layer.thickness * scale;
    }
    c->surface_z[1] = z;  // rpe: the RPE's inner boundary, the floor of the subretinal space
    c->Add(z, kRpe);
    c->Add(z += rpe_, kChoroid);
    c->Add(z += choroid_, kSclera);
    c->Add(z += sclera_, kOrbit);
  }

 private:
  SphereCap ilm_;
  double thickness_scale_, rpe_, choroid_, sclera_;
  SmoothField thickness_field_, ilm_wobble_;
};

double GroupIndex(Tissue t, const OcularMedia& m) {
  switch (t) {
    case kAir:
      return m.air;
    case kCorneaEpithelium:
    case kCornea:
    case kEndothelium:
      return m.cornea;
    case kAqueous:
      return m.aqueous;
    case kIris:
      return m.iris;
    case kCapsuleAnterior:
    case kLensCortex:
    case kLensNucleus:
    case kCapsulePosterior:
      return m.lens;
    case kVitreous:
      return m.vitreous;
    case kChoroid:
    case kSclera:
    case kOrbit:
      return m.choroid;
    default:
      return m.retina;
  }
}

// First intersection t > 0 of the ray o + t·d with the tool (a cylinder of radius r around the
// axis line, from the tip back beyond the volume, closed by a flat disk at the tip).
struct ToolHit {
  double t = std::numeric_limits<double>::infinity();
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();
};

ToolHit IntersectTool(const PhantomTool& tool, const Eigen::Vector3d& o, const Eigen::Vector3d& d) {
  ToolHit hit;
  const Eigen::Vector3d& a = tool.axis;
  const double r = tool.shaft_radius;
  // Cylinder: |(p − tip) − ((p − tip)·a) a|² = r², with (p − tip)·a ≤ 0 (behind the tip).
  const Eigen::Vector3d w = o - tool.tip;
  const Eigen::Vector3d d_perp = d - d.dot(a) * a;
  const Eigen::Vector3d w_perp = w - w.dot(a) * a;
  const double A = d_perp.squaredNorm(), B = 2.0 * d_perp.dot(w_perp),
               C = w_perp.squaredNorm() - r * r;
  if (A > 1e-300) {
    const double disc = B * B - 4 * A * C;
    if (disc >= 0.0) {
      const double sq = std::sqrt(disc);
      for (const double t : {(-B - sq) / (2 * A), (-B + sq) / (2 * A)}) {
        if (t <= 0.0 || t >= hit.t) continue;
        const Eigen::Vector3d p = o + t * d;
        if ((p - tool.tip).dot(a) > 0.0) continue;
        const Eigen::Vector3d v = p - tool.tip;
        hit.t = t;
        hit.normal = (v - v.dot(a) * a).normalized();
        break;
      }
    }
  }
  // End cap: the disk (p − tip)·a = 0, |p − tip| ≤ r.
  const double denom = d.dot(a);
  if (std::abs(denom) > 1e-12) {
    const double t = -w.dot(a) / denom;
    if (t > 0.0 && t < hit.t && (o + t * d - tool.tip).norm() <= r) {
      hit.t = t;
      hit.normal = a;
    }
  }
  return hit;
}

void GaussianKernel(double sigma, std::vector<double>* k) {
  const int half = std::max(1, static_cast<int>(std::ceil(3.5 * sigma)));
  k->assign(2 * half + 1, 0.0);
  double sum = 0.0;
  for (int i = -half; i <= half; ++i) {
    const double v = sigma > 1e-6 ? std::exp(-0.5 * i * i / (sigma * sigma)) : (i == 0 ? 1.0 : 0.0);
    (*k)[i + half] = v;
    sum += v;
  }
  for (double& v : *k) v /= sum;
}

// Seed of B-scan row `row` for stream `stream`: rows are rendered in parallel, each from its own
// generator, so the result depends on the seed alone, not on the number of threads.
std::uint64_t RowSeed(std::uint64_t seed, std::int64_t row, int stream) {
  std::seed_seq seq{static_cast<std::uint32_t>(seed), static_cast<std::uint32_t>(seed >> 32),
                    static_cast<std::uint32_t>(row), static_cast<std::uint32_t>(stream)};
  std::array<std::uint32_t, 2> words{};
  seq.generate(words.begin(), words.end());
  return (static_cast<std::uint64_t>(words[0]) << 32) | words[1];
}

// In-place separable convolution of a complex field along one axis of an (n0, n1, n2) grid,
// lines in parallel.
void ConvolveAxis(std::vector<std::complex<float>>* field, const std::array<std::int64_t, 3>& n,
                  int axis, double sigma) {
  // Along an axis of one sample (a single B-scan) the clamped kernel sums to 1: nothing to do.
  if (sigma < 0.05 || n[axis] == 1) return;
  std::vector<double> k;
  GaussianKernel(sigma, &k);
  const int half = static_cast<int>(k.size() / 2);
  const std::int64_t stride = axis == 0 ? 1 : (axis == 1 ? n[0] : n[0] * n[1]);
  const std::int64_t len = n[axis];
  const std::int64_t count = n[0] * n[1] * n[2] / len;
  constexpr std::int64_t kLinesPerTask = 256;
  ParallelFor((count + kLinesPerTask - 1) / kLinesPerTask, [&](std::int64_t task) {
    std::vector<std::complex<float>> line(static_cast<std::size_t>(len));
    const std::int64_t end = std::min(count, (task + 1) * kLinesPerTask);
    for (std::int64_t line_index = task * kLinesPerTask; line_index < end; ++line_index) {
      std::int64_t start;
      if (axis == 0) {
        start = line_index * n[0];
      } else if (axis == 1) {
        start = (line_index % n[0]) + (line_index / n[0]) * n[0] * n[1];
      } else {
        start = line_index;
      }
      for (std::int64_t i = 0; i < len; ++i) line[i] = (*field)[start + i * stride];
      for (std::int64_t i = 0; i < len; ++i) {
        std::complex<float> acc = 0.0f;
        for (int j = -half; j <= half; ++j) {
          const std::int64_t s = std::clamp<std::int64_t>(i + j, 0, len - 1);
          acc += static_cast<float>(k[j + half]) * line[s];
        }
        (*field)[start + i * stride] = acc;
      }
    }
  });
}

// Σ k² of the kernel ConvolveAxis applies for `sigma` (1 where it applies none): the variance
// that convolution leaves of unit white noise.
double KernelEnergy(double sigma) {
  if (sigma < 0.05) return 1.0;
  std::vector<double> k;
  GaussianKernel(sigma, &k);
  double energy = 0.0;
  for (const double v : k) energy += v * v;
  return energy;
}

bool IsFluid(Tissue t) { return t == kAqueous || t == kVitreous; }

std::string Number(double value) {
  std::ostringstream out;
  out.precision(9);
  out << value;
  return out.str();
}

// Throws std::invalid_argument naming the option, its value and what was expected.
void Require(bool ok, const std::string& field, double value, const std::string& expected) {
  if (!ok) {
    throw std::invalid_argument("phantom option " + field + " = " + Number(value) + ", expected " +
                                expected);
  }
}

void ValidateVariations(const PhantomOptions& o) {
  const ScannerModel& sc = o.scanner;
  Require(std::isfinite(sc.sensitivity_db), "scanner.sensitivity_db", sc.sensitivity_db,
          "a finite level in dB");
  Require(sc.saturation_db > 0.0, "scanner.saturation_db", sc.saturation_db,
          "a level above the noise in dB (> 0, or infinity for none)");
  Require(std::isfinite(sc.display_gamma) && sc.display_gamma > 0.0, "scanner.display_gamma",
          sc.display_gamma, "a finite gamma > 0");
  Require(std::abs(sc.display_offset) <= 1.0, "scanner.display_offset", sc.display_offset,
          "a fraction of full scale in [-1, 1]");
  Require(sc.speckle_grain >= 1.0 && sc.speckle_grain <= 10.0, "scanner.speckle_grain",
          sc.speckle_grain, "a ratio to the point-spread function in [1, 10]");
  Require(std::isfinite(o.attenuation_scale) && o.attenuation_scale >= 0.0, "attenuation_scale",
          o.attenuation_scale, "a finite factor >= 0");
  const FluidScatter& f = o.fluid;
  Require(!std::isnan(f.haze_db) && f.haze_db < std::numeric_limits<double>::infinity(),
          "fluid.haze_db", f.haze_db, "a level in dB (or -infinity for none)");
  Require(std::isfinite(f.haze_attenuation) && f.haze_attenuation >= 0.0, "fluid.haze_attenuation",
          f.haze_attenuation, "a finite attenuation >= 0 [1/m]");
  Require(f.floater_count >= 0 && f.floater_count <= 1000, "fluid.floater_count", f.floater_count,
          "a count in [0, 1000]");
  if (f.floater_count > 0) {
    Require(std::isfinite(f.floater_radius_min) && f.floater_radius_min > 0.0,
            "fluid.floater_radius_min", f.floater_radius_min, "a radius > 0 [m]");
    Require(std::isfinite(f.floater_radius_max) && f.floater_radius_max >= f.floater_radius_min,
            "fluid.floater_radius_max", f.floater_radius_max, "a radius >= floater_radius_min");
    Require(std::isfinite(f.floater_db), "fluid.floater_db", f.floater_db, "a finite level in dB");
    Require(std::isfinite(f.floater_shadow_db) && f.floater_shadow_db >= 0.0,
            "fluid.floater_shadow_db", f.floater_shadow_db, "a finite loss >= 0 in dB");
  }
  const BScanMotion& m = o.motion;
  Require(std::isfinite(m.lateral_rms) && m.lateral_rms >= 0.0, "motion.lateral_rms", m.lateral_rms,
          "a finite rms >= 0 [m]");
  Require(std::isfinite(m.axial_rms) && m.axial_rms >= 0.0, "motion.axial_rms", m.axial_rms,
          "a finite rms >= 0 [m]");
  if (!m.displacement.empty()) {
    Require(static_cast<std::int64_t>(m.displacement.size()) == o.size[1],
            "motion.displacement (its size)", static_cast<double>(m.displacement.size()),
            "one displacement per B-scan, " + std::to_string(o.size[1]));
    for (const Eigen::Vector3d& d : m.displacement) {
      Require(d.allFinite() && d.norm() < 1e-3, "motion.displacement (a norm)", d.norm(),
              "finite displacements under 1 mm");
    }
  }
}

PhantomTool RandomTool(std::mt19937_64& rng, const Anatomy& anatomy, EyeKind kind,
                       const Eigen::Vector3d& fov) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int attempt = 0; attempt < 1000; ++attempt) {
    PhantomTool tool;
    tool.shaft_radius = (kind == EyeKind::kPosterior ? 0.15 : 0.25) * kMm * (0.8 + 0.4 * u(rng));
    const double x = (u(rng) - 0.5) * 0.6 * fov.x();
    const double y = (u(rng) - 0.5) * 0.6 * fov.y();
    const double heading = 2 * std::numbers::pi * u(rng);
    const double pitch = (15.0 + 40.0 * u(rng)) * std::numbers::pi / 180.0;  // below horizontal
    tool.axis = Eigen::Vector3d(std::cos(heading) * std::cos(pitch),
                                std::sin(heading) * std::cos(pitch), std::sin(pitch));
    // Tip depth: in the fluid, clear of tissue by a margin, inside the depth range.
    double z_floor, z_ceiling;
    if (kind == EyeKind::kPosterior) {
      z_floor = anatomy.SurfaceZ(0, x, y) - 0.15 * kMm;
      z_ceiling = 0.1 * kMm;
    } else {
      z_floor = anatomy.SurfaceZ(4, x, y) - 0.2 * kMm;  // above the lens
      const double iris = anatomy.SurfaceZ(2, x, y);
      if (!std::isnan(iris)) z_floor = std::min(z_floor, iris - 0.2 * kMm);
      z_ceiling = anatomy.SurfaceZ(1, x, y) + 0.2 * kMm;
    }
    if (!(z_floor > z_ceiling + 0.1 * kMm)) continue;
    tool.tip = {x, y, z_ceiling + u(rng) * (z_floor - z_ceiling)};
    // The shaft clears the tissue all along its length inside the field of view (it enters
    // through the volume's boundary: a side, or the top, above which it still casts a shadow).
    bool clear = true;
    for (double s = 0.0; clear; s += 0.05 * kMm) {
      const Eigen::Vector3d p = tool.tip - s * tool.axis;
      if (p.z() < 0.0 || std::abs(p.x()) > 0.5 * fov.x() || std::abs(p.y()) > 0.5 * fov.y()) break;
      const Tissue t = anatomy.LabelAt(p + Eigen::Vector3d(0, 0, 1.5 * tool.shaft_radius));
      // In the anterior segment the shaft passes through its corneal incision.
      const bool incision = t == kCornea || t == kCorneaEpithelium || t == kEndothelium;
      clear =
          t == kAqueous || t == kVitreous || t == kAir || (kind == EyeKind::kAnterior && incision);
    }
    if (clear) return tool;
  }
  throw std::runtime_error("could not place a random tool clear of the tissue");
}

// Seeded floaters in the fluid of `anatomy`, in the scene frame.
std::vector<PhantomFloater> PlaceFloaters(const FluidScatter& fluid, const Anatomy& anatomy,
                                          const Eigen::Vector3d& fov, std::uint64_t seed) {
  std::vector<PhantomFloater> out;
  if (fluid.floater_count <= 0) return out;
  // Their own generator: floaters change neither the anatomy nor the speckle of a seed.
  std::mt19937_64 rng(RowSeed(seed, 0, 3));
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int i = 0; i < fluid.floater_count; ++i) {
    for (int attempt = 0; attempt < 200; ++attempt) {
      PhantomFloater f;
      f.radius =
          fluid.floater_radius_min + u(rng) * (fluid.floater_radius_max - fluid.floater_radius_min);
      f.centre = {(u(rng) - 0.5) * fov.x(), (u(rng) - 0.5) * fov.y(), u(rng) * fov.z()};
      f.backscatter_db = fluid.floater_db;
      f.shadow_db = fluid.floater_shadow_db;
      // The whole blob (to where its density is negligible) lies in the fluid and below the
      // top of the range, so that its shadow is the stated one.
      const Eigen::Vector3d reach(0, 0, 2.5 * f.radius);
      if (f.centre.z() >= reach.z() && IsFluid(anatomy.LabelAt(f.centre)) &&
          IsFluid(anatomy.LabelAt(f.centre - reach)) &&
          IsFluid(anatomy.LabelAt(f.centre + reach))) {
        out.push_back(f);
        break;
      }
    }
  }
  return out;
}

// Per-B-scan displacements of the scene (see BScanMotion).
std::vector<Eigen::Vector3d> MakeMotion(const BScanMotion& motion, std::int64_t ny,
                                        std::uint64_t seed) {
  if (!motion.displacement.empty()) return motion.displacement;
  std::vector<Eigen::Vector3d> out(static_cast<std::size_t>(ny), Eigen::Vector3d::Zero());
  if (motion.lateral_rms == 0.0 && motion.axial_rms == 0.0) return out;
  std::mt19937_64 rng(RowSeed(seed, 0, 4));
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (Eigen::Vector3d& d : out) {
    const double x = n(rng), y = n(rng), z = n(rng);
    d = {motion.lateral_rms * x, motion.lateral_rms * y, motion.axial_rms * z};
    mean += d / static_cast<double>(ny);
  }
  for (Eigen::Vector3d& d : out) d -= mean;
  return out;
}

}  // namespace

std::string_view ToString(EyeKind kind) {
  return kind == EyeKind::kAnterior ? "anterior" : "posterior";
}

EyeKind EyeKindFromString(std::string_view text) {
  if (text == "anterior") return EyeKind::kAnterior;
  if (text == "posterior") return EyeKind::kPosterior;
  throw std::invalid_argument("'" + std::string(text) +
                              "' is not an eye kind; expected anterior or posterior");
}

const std::vector<std::string>& SurfaceLabels(EyeKind kind) {
  static const std::vector<std::string> kAnteriorLabels = {"cornea_anterior", "cornea_posterior",
                                                           "iris_anterior",   "iris_posterior",
                                                           "lens_anterior",   "lens_posterior"};
  static const std::vector<std::string> kPosteriorLabels = {"ilm", "rpe"};
  return kind == EyeKind::kAnterior ? kAnteriorLabels : kPosteriorLabels;
}

Phantom MakePhantom(const PhantomOptions& options_in) {
  PhantomOptions options = options_in;
  // One B-scan (size 1 along y) is a scan of its own; along x and depth a scan needs two samples.
  for (int a = 0; a < 3; ++a) {
    const std::int64_t least = a == 1 ? 1 : 2;
    if (options.size[a] < least || options.size[a] > 8192) {
      throw std::invalid_argument("phantom size " + std::to_string(options.size[a]) +
                                  " along axis " + std::to_string(a) + " is out of range [" +
                                  std::to_string(least) + ", 8192]");
    }
  }
  if (options.field_of_view.isZero()) {
    options.field_of_view = options.kind == EyeKind::kAnterior
                                ? Eigen::Vector3d(12 * kMm, 12 * kMm, 12 * kMm)
                                : Eigen::Vector3d(6 * kMm, 6 * kMm, 2.5 * kMm);
  }
  if (!(options.field_of_view.minCoeff() > 0.0) || options.field_of_view.maxCoeff() > 50 * kMm) {
    throw std::invalid_argument("phantom field of view must lie in (0, 50] mm on every axis");
  }
  ValidateVariations(options);
  const Eigen::Vector3d& fov = options.field_of_view;
  const std::int64_t nx = options.size[0], ny = options.size[1], nd = options.size[2];
  const double dx = fov.x() / nx, dy = fov.y() / ny, dd = fov.z() / nd;

  std::mt19937_64 rng(options.seed);
  std::unique_ptr<Anatomy> anatomy;
  if (options.kind == EyeKind::kAnterior) {
    anatomy = std::make_unique<AnteriorAnatomy>(rng, options.randomize_anatomy);
  } else {
    anatomy = std::make_unique<PosteriorAnatomy>(rng, options.randomize_anatomy, fov.z());
  }
  if (options.random_tool && !options.tool) {
    options.tool = RandomTool(rng, *anatomy, options.kind, fov);
  }
  if (options.tool) {
    options.tool->axis.normalize();
    if (!(options.tool->shaft_radius > 0.0)) {
      throw std::invalid_argument("phantom tool shaft radius must be positive");
    }
  }
  const std::vector<PhantomFloater> floaters =
      PlaceFloaters(options.fluid, *anatomy, fov, options.seed);
  const std::vector<Eigen::Vector3d> motion = MakeMotion(options.motion, ny, options.seed);
  const bool has_motion = std::any_of(motion.begin(), motion.end(),
                                      [](const Eigen::Vector3d& d) { return !d.isZero(); });

  // Geometry: lateral x, lateral y centred on 0; sample 0 at z = 0; +z is depth.
  Eigen::Vector3d origin(-0.5 * fov.x() + 0.5 * dx, -0.5 * fov.y() + 0.5 * dy, 0.0);
  const std::array<std::int64_t, 3> grid = {nd, nx, ny};  // depth-fastest working layout
  const auto lateral = [&](std::int64_t ix, std::int64_t iy) {
    return Eigen::Vector2d(origin.x() + ix * dx, origin.y() + iy * dy);
  };

  const std::vector<std::string>& labels = SurfaceLabels(options.kind);
  const int n_surfaces = static_cast<int>(labels.size());
  std::vector<SurfaceTruth> surfaces(n_surfaces);
  for (int s = 0; s < n_surfaces; ++s) {
    surfaces[s].label = labels[s];
    for (HeightMap* h : {&surfaces[s].geometric, &surfaces[s].image}) {
      h->sizes = {nx, ny};
      h->origin = origin;
      h->directions.col(0) = Eigen::Vector3d(dx, 0, 0);
      h->directions.col(1) = Eigen::Vector3d(0, dy, 0);
      h->values.assign(static_cast<std::size_t>(nx * ny), std::numeric_limits<float>::quiet_NaN());
    }
  }

  // Field: per sample, backscatter amplitude × transmission × circular complex Gaussian.
  std::vector<std::complex<float>> field(static_cast<std::size_t>(nd * nx * ny));
  std::vector<std::complex<float>> specular(field.size(), {0.0f, 0.0f});
  const double sensitivity_db = options.scanner.sensitivity_db;  // reference reflector (0 dB)
  const double amplitude_ref = options.scanner.noise_floor * std::pow(10.0, sensitivity_db / 20.0);
  const double sigma_axial = options.scanner.axial_resolution / 2.3548;  // [m, image]
  constexpr int kSub = 4;                                                // sub-steps per sample
  const double h_image = dd / kSub;

  // Per-tissue constants: intensity backscatter and, per geometric metre, amplitude decay.
  std::array<double, kNumTissues> backscatter_of{}, index_of{}, decay_of{}, attenuation_of{};
  const FluidScatter& fluid = options.fluid;
  const bool haze = fluid.haze_db > -std::numeric_limits<double>::infinity();
  for (int t = 0; t < kNumTissues; ++t) {
    backscatter_of[t] = std::pow(10.0, kOptics[t].backscatter_db / 10.0);
    attenuation_of[t] = kOptics[t].attenuation * options.attenuation_scale;
    if (haze && IsFluid(static_cast<Tissue>(t))) {
      // Intensities of independent scatterers add.
      backscatter_of[t] += std::pow(10.0, fluid.haze_db / 10.0);
      attenuation_of[t] += fluid.haze_attenuation;
    }
    index_of[t] = options.optics ? GroupIndex(static_cast<Tissue>(t), options.media) : 1.0;
    decay_of[t] = std::exp(-0.5 * attenuation_of[t] * h_image / index_of[t]);
  }
  // Floaters as Gaussian blobs: intensity backscatter and attenuation at the centre, and how
  // far (squared) from it they are evaluated.
  struct FloaterModel {
    Eigen::Vector3d centre;
    double inverse_radius_sq, reach, backscatter, attenuation;
  };
  std::vector<FloaterModel> floater_models;
  for (const PhantomFloater& f : floaters) {
    const double peak_attenuation =
        f.shadow_db / (10.0 * std::log10(std::numbers::e) * f.radius * std::sqrt(std::numbers::pi));
    floater_models.push_back({f.centre, 1.0 / (f.radius * f.radius), 2.5 * f.radius,
                              std::pow(10.0, f.backscatter_db / 10.0), peak_attenuation});
  }
  // Coarse speckle: the scatterers' complex field (unit white noise) is kept apart from its
  // mean amplitude until it has been correlated (see ScannerModel::speckle_grain).
  const bool coarse_speckle = options.scanner.speckle_grain > 1.0;
  std::vector<float> speckle_amplitude(coarse_speckle ? field.size() : 0);
  std::vector<double> rolloff_of(static_cast<std::size_t>(nd));
  for (std::int64_t k = 0; k < nd; ++k) {
    const double depth_fraction = (k + 0.5) / nd;
    rolloff_of[k] =
        std::pow(10.0, -options.scanner.rolloff_db / 20.0 * depth_fraction * depth_fraction);
  }
  // A bent ray drifts laterally; its column profile is re-evaluated once it has moved this far.
  constexpr double kProfileTolerance = 1 * kUm;

  std::mutex progress_mutex;
  std::int64_t rows_done = 0;
  const auto row_done = [&] {
    if (!options.progress) return;
    const std::lock_guard<std::mutex> lock(progress_mutex);
    options.progress(static_cast<double>(++rows_done) / (2.0 * ny));
  };
  const auto render_row = [&](std::int64_t iy) {
    std::mt19937_64 row_rng(RowSeed(options.seed, iy, 1));
    std::normal_distribution<float> gauss(0.0f, 1.0f);
    std::vector<double> surface_f_prev(n_surfaces);
    ColumnProfile profile;
    // The scene moved by `shift` in this B-scan: the ray through scanner position q meets the
    // scene at q − shift, and everything below is traced in the scene's frame.
    const Eigen::Vector3d shift = motion[static_cast<std::size_t>(iy)];
    for (std::int64_t ix = 0; ix < nx; ++ix) {
      const Eigen::Vector2d xy =
          has_motion ? Eigen::Vector2d(lateral(ix, iy) - shift.head<2>()) : lateral(ix, iy);
      anatomy->Profile(xy.x(), xy.y(), &profile);
      for (int s = 0; s < n_surfaces; ++s) {
        surfaces[s].geometric.at(ix, iy) = static_cast<float>(
            has_motion ? profile.surface_z[s] + shift.z() : profile.surface_z[s]);
      }
      // March along the ray in image-depth sub-steps.
      Eigen::Vector3d p(xy.x(), xy.y(), has_motion ? -shift.z() : 0.0);
      Eigen::Vector3d dir = Eigen::Vector3d::UnitZ();
      Tissue tissue = profile.At(p.z());
      double transmission = 1.0;  // amplitude
      bool hidden = false;
      int refracted = 0;
      // Image depth at which the current straight ray meets the tool.
      double tool_image_depth = std::numeric_limits<double>::infinity();
      Eigen::Vector3d tool_normal = Eigen::Vector3d::Zero();
      // The beam comes from the objective far above the depth window: a tool above the window
      // still shadows the column, so the ray is traced from 1 m before the current point.
      const auto intersect_tool = [&](double image_depth_at_p, double index, bool from_above) {
        if (!options.tool || image_depth_at_p >= tool_image_depth) return;  // already met
        const double kAbove = from_above ? 1.0 : 0.0;
        const ToolHit hit = IntersectTool(*options.tool, p - kAbove * dir, dir);
        if (std::isfinite(hit.t)) {
          tool_image_depth = image_depth_at_p + (hit.t - kAbove) * index;
          tool_normal = hit.normal;
        } else {
          tool_image_depth = std::numeric_limits<double>::infinity();
        }
      };
      intersect_tool(0.0, index_of[tissue], true);
      for (int s = 0; s < n_surfaces; ++s) surface_f_prev[s] = p.z() - profile.surface_z[s];
      const std::int64_t column = (ix + nx * iy) * nd;
      for (std::int64_t k = 0; k < nd; ++k) {
        double backscatter = 0.0;  // mean intensity over the sample
        for (int sub = 0; sub < kSub; ++sub) {
          double image_depth = (k * kSub + sub) * h_image;
          if (image_depth >= tool_image_depth) {
            hidden = true;
            transmission = 0.0;
          }
          // Spend this sub-step's optical path h_image, in pieces that end where the tissue
          // (and so the group index) changes, so that depth is exact optical path length.
          double budget = h_image;
          for (int piece = 0; piece < 8 && budget > 1e-15; ++piece) {
            const double n = index_of[tissue];
            double step = budget / n;  // geometric
            Eigen::Vector3d p_end = p + step * dir;
            if (std::abs(p_end.x() - profile.x) > kProfileTolerance ||
                std::abs(p_end.y() - profile.y) > kProfileTolerance) {
              anatomy->Profile(p_end.x(), p_end.y(), &profile);
            }
            Tissue next = profile.At(p_end.z());
            if (next != tissue) {
              // The boundary along this piece, by bisection (the label is monotonic over it).
              double lo = 0.0, hi = step;
              for (int it = 0; it < 30; ++it) {
                const double mid = 0.5 * (lo + hi);
                if (profile.At((p + mid * dir).z()) == tissue)
                  lo = mid;
                else
                  hi = mid;
              }
              step = hi;
              p_end = p + step * dir;
              next = profile.At(p_end.z());
            }
            // Surfaces crossed in this piece (uniform medium: optical depth linear in z).
            for (int s = 0; s < n_surfaces; ++s) {
              const double f = p_end.z() - profile.surface_z[s];
              const double f0 = surface_f_prev[s];
              if (f0 < 0.0 && f >= 0.0 && !hidden && std::isnan(surfaces[s].image.at(ix, iy))) {
                surfaces[s].image.at(ix, iy) =
                    static_cast<float>(image_depth + f0 / (f0 - f) * step * n);
              }
              surface_f_prev[s] = f;
            }
            const double fraction = step * n / h_image;
            double floater_backscatter = 0.0, floater_attenuation = 0.0;
            if (!floater_models.empty() && IsFluid(tissue)) {
              const Eigen::Vector3d mid = p + 0.5 * step * dir;
              for (const FloaterModel& f : floater_models) {
                if (std::abs(mid.z() - f.centre.z()) > f.reach) continue;
                const double r2 = (mid - f.centre).squaredNorm();
                if (r2 > f.reach * f.reach) continue;
                const double density = std::exp(-r2 * f.inverse_radius_sq);
                floater_backscatter += f.backscatter * density;
                floater_attenuation += f.attenuation * density;
              }
            }
            if (floater_backscatter > 0.0 || floater_attenuation > 0.0) {
              backscatter += fraction * (backscatter_of[tissue] + floater_backscatter) *
                             transmission * transmission;
              transmission *=
                  std::exp(-0.5 * (attenuation_of[tissue] + floater_attenuation) * step);
            } else {
              backscatter += fraction * backscatter_of[tissue] * transmission * transmission;
              transmission *= fraction == 1.0 ? decay_of[tissue]
                                              : std::exp(-0.5 * attenuation_of[tissue] * step);
            }
            if (anatomy->Hides(tissue)) hidden = true;
            budget -= step * n;
            image_depth += step * n;
            p = p_end;
            if (next != tissue && options.optics && refracted < anatomy->RefractingSurfaceCount()) {
              const SphereCap& cap = anatomy->RefractingSurface(refracted);
              const double z_cap = cap.Z(p.x(), p.y());
              if (!std::isnan(z_cap) && std::abs(p.z() - z_cap) < 1e-9) {
                // Bend the ray where it crosses the corneal surface (Snell's law).
                dir = Refract(dir, cap.Normal(p), n, index_of[next]);
                ++refracted;
                intersect_tool(image_depth, index_of[next], false);
              }
            }
            tissue = next;
          }
        }
        backscatter /= kSub;  // each sub-step's pieces add up to weight 1
        const double amplitude =
            amplitude_ref * std::sqrt(backscatter) * rolloff_of[k] / std::sqrt(2.0);
        if (coarse_speckle) {
          const float re = gauss(row_rng), im = gauss(row_rng);
          speckle_amplitude[column + k] = static_cast<float>(amplitude);
          field[column + k] = std::complex<float>(re, im);
        } else {
          field[column + k] = std::complex<float>(static_cast<float>(amplitude * gauss(row_rng)),
                                                  static_cast<float>(amplitude * gauss(row_rng)));
        }
      }
      if (std::isfinite(tool_image_depth) && tool_image_depth < fov.z()) {
        // A metal surface: a coherent specular reflection, strongest where its normal faces
        // the beam, placed at its exact depth through the axial point-spread function.
        const double facing = std::max(0.0, -tool_normal.dot(dir));
        const double amplitude =
            amplitude_ref * std::pow(10.0, 8.0 / 20.0) * std::pow(facing, 3.0) *
            std::pow(10.0,
                     -options.scanner.rolloff_db / 20.0 * std::pow(tool_image_depth / fov.z(), 2));
        const double centre = tool_image_depth / dd - 0.5;  // in samples (sample k at (k+0.5)·dd)
        const int k0 = static_cast<int>(std::floor(centre - 4 * sigma_axial / dd));
        const int k1 = static_cast<int>(std::ceil(centre + 4 * sigma_axial / dd));
        for (int k = std::max(0, k0); k <= std::min<int>(static_cast<int>(nd) - 1, k1); ++k) {
          const double u = (k - centre) * dd / sigma_axial;
          specular[column + k] +=
              std::complex<float>(static_cast<float>(amplitude * std::exp(-0.5 * u * u)), 0.0f);
        }
      }
    }
    row_done();
  };
  ParallelFor(ny, render_row);

  const double sigma_lateral = options.scanner.lateral_resolution / 2.3548;
  if (coarse_speckle) {
    // Correlate the unit white field so that, after the PSF's blur below, its correlation is
    // grain · σ_PSF per axis (Gaussians' variances add), then give it the scatterers' mean
    // amplitude scaled so that the blurred field's mean intensity is what it is at grain 1
    // (the PSF alone leaves Σk² of white noise's variance; both blurs together about that of
    // a Gaussian of grain · σ_PSF).
    const double grain = options.scanner.speckle_grain;
    const double extra = std::sqrt(grain * grain - 1.0);
    const std::array<double, 3> sigma_psf = {sigma_axial / dd, sigma_lateral / dx,
                                             sigma_lateral / dy};
    double energy_ratio = 1.0;
    for (int axis = 0; axis < 3; ++axis) {
      if (grid[axis] == 1) continue;  // not blurred along it, by either kernel
      ConvolveAxis(&field, grid, axis, extra * sigma_psf[axis]);
      energy_ratio *= KernelEnergy(sigma_psf[axis]) / KernelEnergy(grain * sigma_psf[axis]);
    }
    const float gain = static_cast<float>(std::sqrt(energy_ratio));
    for (std::size_t i = 0; i < field.size(); ++i) field[i] *= gain * speckle_amplitude[i];
  }

  // Blur the speckle field by the point-spread function (the specular term is already shaped
  // axially), then add both, the lateral blur to the specular term too.
  ConvolveAxis(&field, grid, 0, sigma_axial / dd);
  ConvolveAxis(&field, grid, 1, sigma_lateral / dx);
  ConvolveAxis(&field, grid, 2, sigma_lateral / dy);
  ConvolveAxis(&specular, grid, 1, sigma_lateral / dx);
  ConvolveAxis(&specular, grid, 2, sigma_lateral / dy);

  // Volume in the requested axis order.
  Eigen::Matrix3d directions;
  std::array<std::int64_t, 3> sizes;
  const Eigen::Vector3d step_x(dx, 0, 0), step_y(0, dy, 0), step_d(0, 0, dd);
  if (options.depth_fastest) {
    directions << step_d, step_x, step_y;
    sizes = {nd, nx, ny};
  } else {
    directions << step_x, step_y, step_d;
    sizes = {nx, ny, nd};
  }
  // Sample k's centre is at image depth (k + 0.5)·dd below the plane z = 0, so sample 0's
  // centre lies 0.5·dd / n below it in the medium the scan starts in (air above a cornea,
  // vitreous above a retina): that is where the header puts it, and depth below it is image
  // depth (optical path when optics are on).
  const double top_index =
      options.optics
          ? GroupIndex(options.kind == EyeKind::kAnterior ? kAir : kVitreous, options.media)
          : 1.0;
  const Eigen::Vector3d volume_origin = origin + Eigen::Vector3d(0, 0, 0.5 * dd / top_index);
  Volume volume(options.voxel_type, sizes, volume_origin, directions);
  const ScannerModel& sc = options.scanner;
  const double saturation_magnitude =
      std::isinf(sc.saturation_db) ? std::numeric_limits<double>::infinity()
                                   : sc.noise_floor * std::pow(10.0, sc.saturation_db / 20.0);
  const auto detect_row = [&](std::int64_t iy) {
    std::mt19937_64 row_rng(RowSeed(options.seed, iy, 2));
    std::normal_distribution<float> gauss(0.0f, 1.0f);
    for (std::int64_t ix = 0; ix < nx; ++ix) {
      const std::int64_t column = (ix + nx * iy) * nd;
      for (std::int64_t k = 0; k < nd; ++k) {
        const std::complex<double> noise(sc.noise_floor * gauss(row_rng),
                                         sc.noise_floor * gauss(row_rng));
        double magnitude = std::abs(std::complex<double>(field[column + k]) +
                                    std::complex<double>(specular[column + k]) + noise);
        if (magnitude > saturation_magnitude) magnitude = saturation_magnitude;
        const double db = 20.0 * std::log10(magnitude / sc.noise_floor + 1e-12);
        double normalized = std::clamp((db - sc.floor_db) / sc.dynamic_range_db, 0.0, 1.0);
        if (sc.display_gamma != 1.0) normalized = std::pow(normalized, sc.display_gamma);
        if (sc.display_offset != 0.0) {
          normalized = std::clamp(sc.display_offset + normalized, 0.0, 1.0);
        }
        const std::int64_t offset =
            options.depth_fastest ? volume.Offset(k, ix, iy) : volume.Offset(ix, iy, k);
        switch (options.voxel_type) {
          case VoxelType::kUInt8:
            volume.SetValue(offset, normalized * 255.0);
            break;
          case VoxelType::kUInt16:
            volume.SetValue(offset, normalized * 65535.0);
            break;
          case VoxelType::kFloat32:
            volume.SetValue(offset, db);
            break;
        }
      }
    }
    row_done();
  };
  ParallelFor(ny, detect_row);
  // Image truth is measured from the plane of sample 0's leading edge (z = 0); shift it and the
  // geometric truth to the convention "depth from sample 0's centre" used by segmentation.
  for (SurfaceTruth& s : surfaces) {
    for (HeightMap* h : {&s.geometric, &s.image}) {
      h->origin = volume_origin;
      const double shift = h == &s.geometric ? 0.5 * dd / top_index : 0.5 * dd;
      for (float& v : h->values) {
        if (!std::isnan(v)) v -= static_cast<float>(shift);
      }
    }
    for (std::size_t i = 0; i < s.image.values.size(); ++i) {
      float& v = s.image.values[i];
      if (!std::isnan(v) && (v < 0.0f || v > static_cast<float>((nd - 1) * dd))) {
        v = std::numeric_limits<float>::quiet_NaN();
      }
    }
  }

  Phantom out;
  out.volume = std::move(volume);
  out.surfaces = std::move(surfaces);
  out.tool = options.tool;
  out.floaters = floaters;
  out.motion = motion;
  out.options = options;
  out.options.progress = nullptr;  // the caller's callback need not outlive this call
  return out;
}

}  // namespace sclera
