#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <vector>

#include "engine/execution/run_record.h"

namespace sclera {

/// The pictures' fixed size [pixels]: `joints.png` is kRunPlotWidth × kJointsPlotHeight,
/// `tip_error.png` kRunPlotWidth × kTipPlotHeight.
inline constexpr int kRunPlotWidth = 1600;
inline constexpr int kJointsPlotHeight = 1200;
inline constexpr int kTipPlotHeight = 500;

/// The arm DOFs `joints.png` shows, one panel each: θ1 θ2 d3 θ4 d5 (RecordSample's first five).
inline constexpr int kRunPlotArmDofs = 5;

/// A plot area in a picture [pixels]: columns left…right and rows top…bottom, both inclusive.
/// The traces, grid and event markers are drawn inside it; ticks and labels outside.
struct PlotRect {
  int left = 0, top = 0, right = 0, bottom = 0;
};

/// The panel of arm DOF `dof` (0…4: θ1 θ2 d3 θ4 d5) in `joints.png`: commanded and measured,
/// in the record's units (deg, mm).
/// @throws std::out_of_range when `dof` is not 0…4.
[[nodiscard]] PlotRect JointsPanelRect(int dof);
/// The narrow strip under that panel: command − measured, on its own scale (millidegrees for
/// the revolute joints, µm for the prismatic ones), zero drawn as a grey line.
/// @throws std::out_of_range when `dof` is not 0…4.
[[nodiscard]] PlotRect JointsErrorRect(int dof);
/// The plot area of `tip_error.png`: the tip's tracking error in µm.
[[nodiscard]] PlotRect TipErrorRect();

/// The time axis both pictures share: time t [s] is drawn at column
/// `left + round((t − t0) / (t1 − t0) · (right − left))`, the same in every panel.
struct RunPlotTimeAxis {
  double t0 = 0.0, t1 = 1.0;  ///< the span plotted [s]
  int left = 0, right = 1;    ///< the columns of t0 and t1
  /// The column of time t [s] (the formula above; not clamped to left…right).
  [[nodiscard]] int Column(double t) const;
};

/// The time axis WriteRunPlots draws for these samples and events: t0 and t1 are the earliest
/// and latest finite time among the samples' and the events' (a single instant is widened by
/// 1 ms either side); left and right are the plot areas' edges (JointsPanelRect, TipErrorRect).
/// @throws std::invalid_argument when no sample has a finite time.
[[nodiscard]] RunPlotTimeAxis RunPlotTimeAxisFor(const std::vector<RecordSample>& samples,
                                                 const std::vector<RecordEvent>& events);

/// The pictures' colours (RGB; a reader of the legend or a test looks for these). Traces and
/// markers are drawn without anti-aliasing, so that their pixels carry exactly these values.
using PlotRgb = std::array<std::uint8_t, 3>;
inline constexpr PlotRgb kPlotCommandRgb = {31, 119, 180};      ///< blue, drawn 3 px wide
inline constexpr PlotRgb kPlotMeasuredRgb = {255, 127, 14};     ///< orange, 1 px over it
inline constexpr PlotRgb kPlotTrackingRgb = {44, 160, 44};      ///< green: command − measured
inline constexpr PlotRgb kPlotTipErrorRgb = {23, 80, 160};      ///< dark blue
inline constexpr PlotRgb kPlotBoundRgb = {214, 39, 40};         ///< red, dashed
inline constexpr PlotRgb kPlotPhaseEventRgb = {120, 120, 120};  ///< grey: kind "phase"
inline constexpr PlotRgb kPlotFaultEventRgb = {200, 0, 160};    ///< magenta: a kind with "fault",
                                                                ///< "abort" or "error" in it
inline constexpr PlotRgb kPlotOtherEventRgb = {148, 103, 189};  ///< purple: stop, retraction, …

/// Writes PNG pictures of an executed run into `dir` (created if missing) and returns the
/// files written: `joints.png` (kRunPlotWidth × kJointsPlotHeight), one panel per arm DOF
/// θ1 θ2 d3 θ4 d5 stacked on a shared time axis [s], commanded and measured in deg or mm with
/// the tracking error (command − measured, in millidegrees or µm) in a strip under each; and
/// `tip_error.png` (kRunPlotWidth × kTipPlotHeight), `tip_error` in µm against time with a
/// dashed line at `tip_bound`. Both mark the events as vertical lines labelled with the phase's
/// name, the fault's detail or the event's kind (colours kPlot*EventRgb).
///
/// Long runs are drawn as the least and greatest value of the samples in each pixel column,
/// joined to the next column's; a non-finite value is skipped (and breaks the trace), a constant
/// signal is drawn mid-panel on a ±1 unit scale. Not for the control loop (it allocates).
/// @param samples in time order (SI: rad, m, s).
/// @param tip_error [m] per sample: |commanded tip − measured tip|.
/// @param tip_bound [m] the bound drawn on `tip_error.png`.
/// @throws std::invalid_argument when `samples` is empty or has no finite time, when
///   `tip_error`'s size differs from `samples`', or when `tip_bound` is not positive and finite.
/// @throws std::runtime_error when `dir` or a picture cannot be written.
std::vector<std::filesystem::path> WriteRunPlots(const std::vector<RecordSample>& samples,
                                                 const std::vector<RecordEvent>& events,
                                                 const std::vector<double>& tip_error,
                                                 const std::filesystem::path& dir,
                                                 double tip_bound = 50e-6);

}  // namespace sclera
