// WriteRunPlots: OpenCV stays in this file.
#include "engine/execution/run_plots.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>

#include <fmt/format.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace sclera {
namespace {

// Layout [pixels]. Both pictures: a header (title and legend), a band for the events' labels,
// then the plots, whose columns are the same in both (one time axis).
constexpr int kLeft = 130, kRight = 1570;
constexpr int kPlotsTop = 96;
constexpr int kLabelRows = 3, kLabelRowHeight = 16, kLabelBandTop = 40;
// joints.png: per arm DOF, a panel, the strip's caption, the strip, a gap.
constexpr int kPanelHeight = 136, kCaptionHeight = 18, kStripHeight = 40, kPanelPitch = 212;
// tip_error.png
constexpr int kTipBottom = 439;

constexpr double kTitleFont = 0.7, kFont = 0.5, kSmallFont = 0.42;
const cv::Scalar kInk(20, 20, 20);
const cv::Scalar kGrid(228, 228, 228);
const cv::Scalar kZero(170, 170, 170);
const cv::Scalar kWhite(255, 255, 255);

cv::Scalar Bgr(const PlotRgb& c) { return {double(c[2]), double(c[1]), double(c[0])}; }

cv::Rect ToCv(const PlotRect& r) {
  return {r.left, r.top, r.right - r.left + 1, r.bottom - r.top + 1};
}

int TextWidth(const std::string& text, double scale, int thickness = 1) {
  int base = 0;
  return cv::getTextSize(text, cv::FONT_HERSHEY_SIMPLEX, scale, thickness, &base).width;
}

void Text(cv::Mat* image, const std::string& text, cv::Point at, double scale,
          const cv::Scalar& colour = kInk, int thickness = 1) {
  cv::putText(*image, text, at, cv::FONT_HERSHEY_SIMPLEX, scale, colour, thickness, cv::LINE_AA);
}

// `text` read bottom to top, its left edge at column x, centred on row `centre`.
void VerticalText(cv::Mat* image, const std::string& text, int x, int centre, double scale) {
  int base = 0;
  const cv::Size size = cv::getTextSize(text, cv::FONT_HERSHEY_SIMPLEX, scale, 1, &base);
  cv::Mat flat(size.height + base + 4, size.width + 4, CV_8UC3, kWhite);
  Text(&flat, text, {2, size.height + 2}, scale);
  cv::Mat upright;
  cv::rotate(flat, upright, cv::ROTATE_90_COUNTERCLOCKWISE);
  cv::Rect to(x, centre - upright.rows / 2, upright.cols, upright.rows);
  const cv::Rect clipped = to & cv::Rect(0, 0, image->cols, image->rows);
  if (clipped.area() == 0) return;
  upright(cv::Rect(clipped.x - to.x, clipped.y - to.y, clipped.width, clipped.height))
      .copyTo((*image)(clipped));
}

// Printable ASCII only (the Hershey fonts have nothing else), at most `n` characters.
std::string Short(const std::string& text, std::size_t n) {
  std::string s;
  for (const char c : text) s += (c >= 0x20 && c < 0x7f) ? c : '?';
  if (s.size() > n) s = s.substr(0, n - 3) + "...";
  return s;
}

// A value axis: lo at row `bottom`, hi at row `top`.
struct ValueAxis {
  double lo = -1.0, hi = 1.0;
  int top = 0, bottom = 1;
  [[nodiscard]] int Row(double v) const {
    const double f = (v - lo) / (hi - lo);
    return bottom - static_cast<int>(std::lround(f * static_cast<double>(bottom - top)));
  }
};

// The finite values' span, widened by `pad` of itself on each side, and to ±1 around a constant
// (so that no scale has zero height). `include` is kept inside (a zero line, a bound).
std::pair<double, double> Span(const std::vector<double>& values, double pad,
                               std::optional<double> include = std::nullopt) {
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (const double v : values) {
    if (!std::isfinite(v)) continue;
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
  if (include) {
    lo = std::min(lo, *include);
    hi = std::max(hi, *include);
  }
  if (!(lo <= hi)) return {-1.0, 1.0};  // nothing finite
  const double scale = std::max({1.0, std::abs(lo), std::abs(hi)});
  if (hi - lo <= 1e-12 * scale) {
    const double mid = 0.5 * (lo + hi);
    return {mid - 1.0, mid + 1.0};
  }
  const double d = pad * (hi - lo);
  return {lo - d, hi + d};
}

struct Ticks {
  double step = 1.0;
  int decimals = 0;
  std::vector<double> values;
};

// Steps of 1, 2 or 5 × 10^k, about `target` of them across [lo, hi].
Ticks NiceTicks(double lo, double hi, int target) {
  const double raw = (hi - lo) / target;
  const double magnitude = std::pow(10.0, std::floor(std::log10(raw)));
  Ticks ticks;
  ticks.step = 10.0 * magnitude;
  for (const double m : {1.0, 2.0, 5.0}) {
    if (m * magnitude >= raw) {
      ticks.step = m * magnitude;
      break;
    }
  }
  ticks.decimals = std::max(0, static_cast<int>(-std::floor(std::log10(ticks.step) + 1e-9)));
  for (double k = std::ceil(lo / ticks.step); k * ticks.step <= hi + 1e-9 * ticks.step; k += 1.0) {
    const double v = k * ticks.step;
    ticks.values.push_back(std::abs(v) < 1e-9 * ticks.step ? 0.0 : v);
  }
  return ticks;
}

std::string Format(double v, int decimals) { return fmt::format("{:.{}f}", v, decimals); }

// Value ticks: grid lines across `r`, marks and labels to its left.
void DrawValueTicks(cv::Mat* image, const PlotRect& r, const ValueAxis& y, int target,
                    double font) {
  const Ticks ticks = NiceTicks(y.lo, y.hi, target);
  const int spacing = static_cast<int>(std::lround(26.0 * font));  // a label's height and a gap
  int labelled = std::numeric_limits<int>::max();
  for (const double v : ticks.values) {
    const int row = y.Row(v);
    cv::line(*image, {r.left, row}, {r.right, row}, kGrid, 1);
    cv::line(*image, {r.left - 6, row}, {r.left - 1, row}, kInk, 1);
    if (labelled - row < spacing) continue;  // a narrow strip labels every other tick
    const std::string label = Format(v, ticks.decimals);
    Text(image, label, {r.left - 9 - TextWidth(label, font), row + 5}, font);
    labelled = row;
  }
}

// Time grid lines across `r`; with `labelled`, marks and labels under it.
void DrawTimeTicks(cv::Mat* image, const PlotRect& r, const RunPlotTimeAxis& axis, bool labelled) {
  const Ticks ticks = NiceTicks(axis.t0, axis.t1, 10);
  for (const double t : ticks.values) {
    const int x = axis.Column(t);
    if (x < r.left || x > r.right) continue;
    cv::line(*image, {x, r.top}, {x, r.bottom}, kGrid, 1);
    if (!labelled) continue;
    cv::line(*image, {x, r.bottom + 1}, {x, r.bottom + 6}, kInk, 1);
    const std::string label = Format(t, ticks.decimals);
    Text(image, label, {x - TextWidth(label, kFont) / 2, r.bottom + 22}, kFont);
  }
  if (labelled) {
    const std::string label = "time [s]";
    Text(image, label, {(r.left + r.right - TextWidth(label, kFont)) / 2, r.bottom + 48}, kFont);
  }
}

void DrawFrame(cv::Mat* image, const PlotRect& r) {
  cv::rectangle(*image, {r.left - 1, r.top - 1}, {r.right + 1, r.bottom + 1}, kInk, 1);
}

// One trace: per pixel column, the least and greatest finite value of the samples drawn there,
// joined to the previous drawn column's last value unless a non-finite value came between.
void DrawTrace(cv::Mat* image, const PlotRect& r, const RunPlotTimeAxis& axis, const ValueAxis& y,
               const std::vector<double>& t, const std::vector<double>& v, const cv::Scalar& colour,
               int thickness) {
  struct Bin {
    bool used = false, joined = false;
    double min = 0.0, max = 0.0, first = 0.0, last = 0.0;
  };
  const int width = r.right - r.left + 1;
  std::vector<Bin> bins(static_cast<std::size_t>(width));
  bool gap = false;
  for (std::size_t k = 0; k < t.size(); ++k) {
    if (!std::isfinite(t[k])) continue;
    if (!std::isfinite(v[k])) {
      gap = true;
      continue;
    }
    const int c = std::clamp(axis.Column(t[k]) - r.left, 0, width - 1);
    Bin& b = bins[static_cast<std::size_t>(c)];
    if (!b.used) {
      b = {true, !gap, v[k], v[k], v[k], v[k]};
    } else {
      b.min = std::min(b.min, v[k]);
      b.max = std::max(b.max, v[k]);
      b.last = v[k];
    }
    gap = false;
  }
  // Drawn in the plot area's own coordinates: what a thick line puts outside it is clipped.
  cv::Mat area = (*image)(ToCv(r));
  const auto row = [&](double value) { return y.Row(value) - r.top; };
  int previous = -1;
  for (int c = 0; c < width; ++c) {
    const Bin& b = bins[static_cast<std::size_t>(c)];
    if (!b.used) continue;
    if (previous >= 0 && b.joined) {
      const Bin& p = bins[static_cast<std::size_t>(previous)];
      cv::line(area, {previous, row(p.last)}, {c, row(b.first)}, colour, thickness, cv::LINE_8);
    }
    cv::line(area, {c, row(b.max)}, {c, row(b.min)}, colour, thickness, cv::LINE_8);
    previous = c;
  }
}

enum class EventClass { kPhase, kFault, kOther };

EventClass Classify(const RecordEvent& e) {
  if (e.kind == "phase") return EventClass::kPhase;
  for (const char* word : {"fault", "abort", "error"}) {
    if (e.kind.find(word) != std::string::npos) return EventClass::kFault;
  }
  return EventClass::kOther;
}

cv::Scalar EventColour(EventClass c) {
  switch (c) {
    case EventClass::kPhase:
      return Bgr(kPlotPhaseEventRgb);
    case EventClass::kFault:
      return Bgr(kPlotFaultEventRgb);
    case EventClass::kOther:
      break;
  }
  return Bgr(kPlotOtherEventRgb);
}

// A phase by its name, a fault by its detail (which names its kind), anything else by its kind.
std::string EventLabel(const RecordEvent& e) {
  std::string label = e.kind;
  if (!e.detail.empty()) {
    label = Classify(e) == EventClass::kOther ? e.kind + ": " + e.detail : e.detail;
  }
  return Short(label, 30);
}

// Events as vertical lines from the label band down to row `bottom`, each labelled in the
// first of the band's rows where its label overlaps no other (unlabelled when none is free).
void DrawEvents(cv::Mat* image, const std::vector<RecordEvent>& events, const RunPlotTimeAxis& axis,
                int bottom) {
  std::vector<const RecordEvent*> sorted;
  for (const RecordEvent& e : events) {
    if (std::isfinite(e.t)) sorted.push_back(&e);
  }
  std::stable_sort(sorted.begin(), sorted.end(),
                   [](const RecordEvent* a, const RecordEvent* b) { return a->t < b->t; });
  std::array<std::vector<std::pair<int, int>>, kLabelRows> taken;
  for (const RecordEvent* e : sorted) {
    const int x = axis.Column(e->t);
    const cv::Scalar colour = EventColour(Classify(*e));
    const std::string label = EventLabel(*e);
    const int w = TextWidth(label, kSmallFont);
    int from = x + 4;
    if (from + w > kRunPlotWidth - 4) from = x - 4 - w;
    const int to = from + w;
    int top = kPlotsTop;
    for (int k = 0; k < kLabelRows; ++k) {
      auto& row = taken[static_cast<std::size_t>(k)];
      const bool free = std::none_of(row.begin(), row.end(), [&](const std::pair<int, int>& s) {
        return from < s.second + 8 && s.first < to + 8;
      });
      if (!free) continue;
      row.emplace_back(std::min(from, x), std::max(to, x));
      const int baseline = kLabelBandTop + (k + 1) * kLabelRowHeight;
      Text(image, label, {from, baseline}, kSmallFont, colour);
      top = baseline - 11;
      break;
    }
    cv::line(*image, {x, top}, {x, bottom}, colour, 1, cv::LINE_8);
  }
}

struct LegendItem {
  std::string name;
  cv::Scalar colour;
  int thickness = 2;
  bool dashed = false;
};

// A row of swatches and names ending at the right edge, on the title's baseline.
void DrawLegend(cv::Mat* image, const std::vector<LegendItem>& items, int baseline) {
  constexpr int kSwatch = 26, kSpace = 22;
  int width = 0;
  for (const LegendItem& item : items) width += kSwatch + 6 + TextWidth(item.name, kFont) + kSpace;
  int x = kRight - width + kSpace;
  for (const LegendItem& item : items) {
    const int y = baseline - 5;
    if (item.dashed) {
      cv::line(*image, {x, y}, {x + 9, y}, item.colour, item.thickness, cv::LINE_8);
      cv::line(*image, {x + 15, y}, {x + kSwatch, y}, item.colour, item.thickness, cv::LINE_8);
    } else {
      cv::line(*image, {x, y}, {x + kSwatch, y}, item.colour, item.thickness, cv::LINE_8);
    }
    Text(image, item.name, {x + kSwatch + 6, baseline}, kFont);
    x += kSwatch + 6 + TextWidth(item.name, kFont) + kSpace;
  }
}

std::vector<LegendItem> EventLegend() {
  return {{"phase", Bgr(kPlotPhaseEventRgb), 1},
          {"fault", Bgr(kPlotFaultEventRgb), 1},
          {"other event", Bgr(kPlotOtherEventRgb), 1}};
}

void WritePng(const std::filesystem::path& file, const cv::Mat& image) {
  bool ok = false;
  try {
    ok = cv::imwrite(file.string(), image);
  } catch (const cv::Exception& e) {
    throw std::runtime_error("cannot write " + file.string() + ": " + e.what());
  }
  if (!ok) throw std::runtime_error("cannot write " + file.string());
}

void CheckDof(int dof) {
  if (dof < 0 || dof >= kRunPlotArmDofs) {
    throw std::out_of_range(
        fmt::format("run plots: arm DOF {} (expected 0 to {})", dof, kRunPlotArmDofs - 1));
  }
}

bool Revolute(int dof) { return RecordDofUnit(dof) == "deg"; }

cv::Mat JointsPicture(const std::vector<RecordSample>& samples,
                      const std::vector<RecordEvent>& events, const RunPlotTimeAxis& axis,
                      const std::vector<double>& t) {
  cv::Mat image(kJointsPlotHeight, kRunPlotWidth, CV_8UC3, kWhite);
  Text(&image, "Joints: commanded and measured", {kLeft, 26}, kTitleFont, kInk, 2);
  std::vector<LegendItem> legend = {{"command", Bgr(kPlotCommandRgb), 3},
                                    {"measured", Bgr(kPlotMeasuredRgb), 1},
                                    {"command - measured", Bgr(kPlotTrackingRgb), 1}};
  for (const LegendItem& item : EventLegend()) legend.push_back(item);
  DrawLegend(&image, legend, 26);

  const std::size_t n = samples.size();
  struct Series {
    std::vector<double> command, measured, error;
    ValueAxis y, y_error;
  };
  std::vector<Series> series(kRunPlotArmDofs);
  for (int dof = 0; dof < kRunPlotArmDofs; ++dof) {
    Series& s = series[static_cast<std::size_t>(dof)];
    const auto i = static_cast<std::size_t>(dof);
    const double error_scale = Revolute(dof) ? 180.0 / std::numbers::pi * 1e3 : 1e6;
    s.command.resize(n);
    s.measured.resize(n);
    s.error.resize(n);
    for (std::size_t k = 0; k < n; ++k) {
      s.command[k] = RecordDofToFile(dof, samples[k].command[i]);
      s.measured[k] = RecordDofToFile(dof, samples[k].measured[i]);
      s.error[k] = (samples[k].command[i] - samples[k].measured[i]) * error_scale;
    }
    std::vector<double> both = s.command;
    both.insert(both.end(), s.measured.begin(), s.measured.end());
    const PlotRect panel = JointsPanelRect(dof), strip = JointsErrorRect(dof);
    const auto [lo, hi] = Span(both, 0.06);
    s.y = {lo, hi, panel.top, panel.bottom};
    const auto [elo, ehi] = Span(s.error, 0.1, 0.0);
    s.y_error = {elo, ehi, strip.top, strip.bottom};

    DrawValueTicks(&image, panel, s.y, 5, kFont);
    DrawValueTicks(&image, strip, s.y_error, 5, kSmallFont);
    cv::line(image, {strip.left, s.y_error.Row(0.0)}, {strip.right, s.y_error.Row(0.0)}, kZero, 1);
    const bool last = dof == kRunPlotArmDofs - 1;
    DrawTimeTicks(&image, panel, axis, false);
    DrawTimeTicks(&image, strip, axis, last);
    const std::string name(RecordDofName(dof));
    VerticalText(&image, fmt::format("{} [{}]", name, RecordDofUnit(dof)), 8,
                 (panel.top + panel.bottom) / 2, kFont);
    Text(&image,
         fmt::format("{}: command - measured [{}]", name, Revolute(dof) ? "millideg" : "um"),
         {strip.left + 2, strip.top - 5}, kSmallFont);
  }
  DrawEvents(&image, events, axis, JointsErrorRect(kRunPlotArmDofs - 1).bottom);
  for (int dof = 0; dof < kRunPlotArmDofs; ++dof) {
    const Series& s = series[static_cast<std::size_t>(dof)];
    const PlotRect panel = JointsPanelRect(dof), strip = JointsErrorRect(dof);
    DrawTrace(&image, panel, axis, s.y, t, s.command, Bgr(kPlotCommandRgb), 3);
    DrawTrace(&image, panel, axis, s.y, t, s.measured, Bgr(kPlotMeasuredRgb), 1);
    DrawTrace(&image, strip, axis, s.y_error, t, s.error, Bgr(kPlotTrackingRgb), 1);
    DrawFrame(&image, panel);
    DrawFrame(&image, strip);
  }
  return image;
}

cv::Mat TipPicture(const std::vector<RecordEvent>& events, const RunPlotTimeAxis& axis,
                   const std::vector<double>& t, const std::vector<double>& tip_error,
                   double tip_bound) {
  cv::Mat image(kTipPlotHeight, kRunPlotWidth, CV_8UC3, kWhite);
  std::vector<double> um(tip_error.size());
  std::optional<std::size_t> worst;
  for (std::size_t k = 0; k < tip_error.size(); ++k) {
    um[k] = tip_error[k] * 1e6;
    if (std::isfinite(um[k]) && std::isfinite(t[k]) && (!worst || um[k] > um[*worst])) worst = k;
  }
  const double bound = tip_bound * 1e6;
  const std::string title = "Tip tracking error";
  Text(&image, title, {kLeft, 26}, kTitleFont, kInk, 2);
  std::string summary = "|commanded - measured|";
  if (worst) summary += fmt::format(", at most {:.1f} um at {:.3f} s", um[*worst], t[*worst]);
  Text(&image, summary, {kLeft + TextWidth(title, kTitleFont, 2) + 12, 26}, kFont);
  std::vector<LegendItem> legend = {{"tip error", Bgr(kPlotTipErrorRgb), 1},
                                    {"bound", Bgr(kPlotBoundRgb), 1, true}};
  for (const LegendItem& item : EventLegend()) legend.push_back(item);
  DrawLegend(&image, legend, 26);

  const PlotRect r = TipErrorRect();
  auto [lo, hi] = Span(um, 0.06, bound);
  // An error is a distance: its scale starts at zero (unless a value says otherwise).
  if (std::none_of(um.begin(), um.end(), [](double v) { return v < 0.0; })) lo = 0.0;
  const ValueAxis y{lo, hi, r.top, r.bottom};
  DrawValueTicks(&image, r, y, 6, kFont);
  DrawTimeTicks(&image, r, axis, true);
  VerticalText(&image, "tip error [um]", 8, (r.top + r.bottom) / 2, kFont);

  const int row = y.Row(bound);
  const cv::Scalar red = Bgr(kPlotBoundRgb);
  for (int x = r.left; x <= r.right; x += 12) {
    cv::line(image, {x, row}, {std::min(x + 7, r.right), row}, red, 1, cv::LINE_8);
  }
  const std::string label = fmt::format("bound {:g} um", bound);
  Text(&image, label, {r.right - 6 - TextWidth(label, kFont), row - 6}, kFont, red);

  DrawEvents(&image, events, axis, r.bottom);
  DrawTrace(&image, r, axis, y, t, um, Bgr(kPlotTipErrorRgb), 1);
  DrawFrame(&image, r);
  return image;
}

}  // namespace

PlotRect JointsPanelRect(int dof) {
  CheckDof(dof);
  const int top = kPlotsTop + dof * kPanelPitch;
  return {kLeft, top, kRight, top + kPanelHeight - 1};
}

PlotRect JointsErrorRect(int dof) {
  CheckDof(dof);
  const int top = kPlotsTop + dof * kPanelPitch + kPanelHeight + kCaptionHeight;
  return {kLeft, top, kRight, top + kStripHeight - 1};
}

PlotRect TipErrorRect() { return {kLeft, kPlotsTop, kRight, kTipBottom}; }

int RunPlotTimeAxis::Column(double t) const {
  const double f = (t - t0) / (t1 - t0);
  return left + static_cast<int>(std::lround(f * static_cast<double>(right - left)));
}

RunPlotTimeAxis RunPlotTimeAxisFor(const std::vector<RecordSample>& samples,
                                   const std::vector<RecordEvent>& events) {
  double t0 = std::numeric_limits<double>::infinity(), t1 = -t0;
  for (const RecordSample& s : samples) {
    if (!std::isfinite(s.t)) continue;
    t0 = std::min(t0, s.t);
    t1 = std::max(t1, s.t);
  }
  if (!(t0 <= t1)) {
    throw std::invalid_argument(
        fmt::format("run plots: none of the {} samples has a finite time (t)", samples.size()));
  }
  for (const RecordEvent& e : events) {
    if (!std::isfinite(e.t)) continue;
    t0 = std::min(t0, e.t);
    t1 = std::max(t1, e.t);
  }
  if (t1 - t0 <= 1e-12 * std::max(1.0, std::abs(t0))) {
    t0 -= 1e-3;
    t1 += 1e-3;
  }
  return {t0, t1, kLeft, kRight};
}

std::vector<std::filesystem::path> WriteRunPlots(const std::vector<RecordSample>& samples,
                                                 const std::vector<RecordEvent>& events,
                                                 const std::vector<double>& tip_error,
                                                 const std::filesystem::path& dir,
                                                 double tip_bound) {
  if (samples.empty()) {
    throw std::invalid_argument("run plots: no samples (a run's plots need at least one)");
  }
  if (tip_error.size() != samples.size()) {
    throw std::invalid_argument(
        fmt::format("run plots: {} tip errors for {} samples (expected one per sample)",
                    tip_error.size(), samples.size()));
  }
  if (!std::isfinite(tip_bound) || tip_bound <= 0.0) {
    throw std::invalid_argument(
        fmt::format("run plots: tip_bound {} m (expected a positive finite distance)", tip_bound));
  }
  const RunPlotTimeAxis axis = RunPlotTimeAxisFor(samples, events);
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) throw std::runtime_error("cannot create " + dir.string() + ": " + ec.message());

  std::vector<double> t(samples.size());
  for (std::size_t k = 0; k < samples.size(); ++k) t[k] = samples[k].t;
  const std::filesystem::path joints = dir / "joints.png", tip = dir / "tip_error.png";
  WritePng(joints, JointsPicture(samples, events, axis, t));
  WritePng(tip, TipPicture(events, axis, t, tip_error, tip_bound));
  return {joints, tip};
}

}  // namespace sclera
