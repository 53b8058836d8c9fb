#include "engine/execution/run_plots.h"

#include <cmath>
#include <filesystem>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "tests/support/test_data.h"

namespace sclera {
namespace {

using ::testing::HasSubstr;
using ::testing::ThrowsMessage;

constexpr double kPeriod = 1e-3;    // [s] one control cycle
constexpr double kLag = 0.040;      // [s] the measurement follows the command this late
constexpr double kFrequency = 0.5;  // [Hz] of the commanded sine: one peak, at t = 0.5 s
constexpr double kStepTime = 1.2;   // [s] the tip error steps from 10 µm to 80 µm
constexpr double kFaultTime = 1.5, kRetractionTime = 1.7;  // [s]

// Arm DOF i's commanded value at time t (SI): a sine about a mid-range value.
double Command(int i, double t) {
  constexpr double kMid[] = {0.1, -0.2, 10e-3, 0.5, 1e-3};
  constexpr double kAmplitude[] = {0.2, 0.1, 2e-3, 0.3, 0.5e-3};
  return kMid[i] + kAmplitude[i] * std::sin(2.0 * std::numbers::pi * kFrequency * t);
}

struct SyntheticRun {
  std::vector<RecordSample> samples;
  std::vector<RecordEvent> events;
  std::vector<double> tip_error;  // [m]
};

// Two seconds at 1 kHz: each arm DOF commanded a sine and measured kLag behind it; the tip error
// 10 µm, then 80 µm from kStepTime (past the 50 µm bound); a phase at 0, a fault, a retraction.
SyntheticRun Synthetic() {
  SyntheticRun run;
  for (int k = 0; k < 2000; ++k) {
    RecordSample s;
    s.t = kPeriod * k;
    for (int i = 0; i < kRunPlotArmDofs; ++i) {
      s.command[static_cast<std::size_t>(i)] = Command(i, s.t);
      s.measured[static_cast<std::size_t>(i)] = Command(i, s.t - kLag);
    }
    run.samples.push_back(s);
    run.tip_error.push_back(s.t < kStepTime ? 10e-6 : 80e-6);
  }
  run.events = {{0.0, "phase", "approach"},
                {kFaultTime, "fault", "tracking_error on d3: 0.3 mm"},
                {kRetractionTime, "retraction", "to the safe depth"}};
  return run;
}

bool Is(const cv::Mat& image, int row, int col, const PlotRgb& rgb) {
  const cv::Vec3b& p = image.at<cv::Vec3b>(row, col);
  return p[0] == rgb[2] && p[1] == rgb[1] && p[2] == rgb[0];
}

int CountInColumn(const cv::Mat& image, const PlotRect& r, int col, const PlotRgb& rgb) {
  int n = 0;
  for (int row = r.top; row <= r.bottom; ++row) n += Is(image, row, col, rgb) ? 1 : 0;
  return n;
}

int Count(const cv::Mat& image, const PlotRect& r, const PlotRgb& rgb) {
  int n = 0;
  for (int col = r.left; col <= r.right; ++col) n += CountInColumn(image, r, col, rgb);
  return n;
}

cv::Mat Read(const std::filesystem::path& file) {
  cv::Mat image = cv::imread(file.string(), cv::IMREAD_COLOR);
  EXPECT_FALSE(image.empty()) << file;
  return image;
}

struct Pictures {
  cv::Mat joints, tip;
};

Pictures Write(const SyntheticRun& run, const std::string& name) {
  const std::filesystem::path dir = test::TempDir(name) / "plots";
  const std::vector<std::filesystem::path> files =
      WriteRunPlots(run.samples, run.events, run.tip_error, dir);
  EXPECT_EQ(files, (std::vector<std::filesystem::path>{dir / "joints.png", dir / "tip_error.png"}));
  return {Read(dir / "joints.png"), Read(dir / "tip_error.png")};
}

TEST(RunPlots, WritesBothPicturesAtTheirSizesOnWhite) {
  const Pictures p = Write(Synthetic(), "run_plots_sizes");
  ASSERT_EQ(p.joints.cols, 1600);
  ASSERT_EQ(p.joints.rows, 1200);
  ASSERT_EQ(p.tip.cols, 1600);
  ASSERT_EQ(p.tip.rows, 500);
  for (const cv::Mat* image : {&p.joints, &p.tip}) {
    EXPECT_TRUE(Is(*image, 2, 2, {255, 255, 255}));
    EXPECT_TRUE(Is(*image, image->rows - 3, image->cols - 3, {255, 255, 255}));
  }
}

TEST(RunPlots, TheTimeAxisSpansTheSamplesAndEventsAcrossThePlotAreas) {
  SyntheticRun run = Synthetic();
  run.events.push_back({2.5, "stop", "operator"});  // after the last sample (1.999 s)
  const RunPlotTimeAxis axis = RunPlotTimeAxisFor(run.samples, run.events);
  EXPECT_DOUBLE_EQ(axis.t0, 0.0);
  EXPECT_DOUBLE_EQ(axis.t1, 2.5);
  for (int i = 0; i < kRunPlotArmDofs; ++i) {
    EXPECT_EQ(axis.left, JointsPanelRect(i).left);
    EXPECT_EQ(axis.right, JointsPanelRect(i).right);
    EXPECT_EQ(axis.left, JointsErrorRect(i).left);
    EXPECT_EQ(axis.right, JointsErrorRect(i).right);
  }
  EXPECT_EQ(axis.left, TipErrorRect().left);
  EXPECT_EQ(axis.right, TipErrorRect().right);
  EXPECT_EQ(axis.Column(0.0), axis.left);
  EXPECT_EQ(axis.Column(2.5), axis.right);
  EXPECT_EQ(axis.Column(1.25), (axis.left + axis.right) / 2);
  // Panels stacked in order, each strip under its panel, all inside the picture.
  for (int i = 0; i < kRunPlotArmDofs; ++i) {
    EXPECT_LT(JointsPanelRect(i).bottom, JointsErrorRect(i).top);
    if (i > 0) {
      EXPECT_LT(JointsErrorRect(i - 1).bottom, JointsPanelRect(i).top);
    }
  }
  EXPECT_LT(JointsErrorRect(kRunPlotArmDofs - 1).bottom, kJointsPlotHeight);
  EXPECT_LT(TipErrorRect().bottom, kTipPlotHeight);
  EXPECT_THROW((void)JointsPanelRect(5), std::out_of_range);
}

TEST(RunPlots, EachPanelShowsCommandAndMeasurementAndTheMeasurementLagsByTheKnownDelay) {
  const SyntheticRun run = Synthetic();
  const Pictures p = Write(run, "run_plots_joints");
  const RunPlotTimeAxis axis = RunPlotTimeAxisFor(run.samples, run.events);
  const int width = axis.right - axis.left + 1;
  for (int i = 0; i < kRunPlotArmDofs; ++i) {
    const PlotRect panel = JointsPanelRect(i), strip = JointsErrorRect(i);
    EXPECT_GE(Count(p.joints, panel, kPlotMeasuredRgb), width) << "DOF " << i;
    EXPECT_GE(Count(p.joints, panel, kPlotCommandRgb), width) << "DOF " << i;
    EXPECT_EQ(Count(p.joints, strip, kPlotMeasuredRgb), 0) << "DOF " << i;
    // The tracking error (a few % of the motion) has its own scale: it fills most of the strip.
    int top = strip.bottom, bottom = strip.top;
    for (int row = strip.top; row <= strip.bottom; ++row) {
      for (int col = strip.left; col <= strip.right; ++col) {
        if (!Is(p.joints, row, col, kPlotTrackingRgb)) continue;
        top = std::min(top, row);
        bottom = std::max(bottom, row);
      }
    }
    EXPECT_GT(bottom - top, 0.6 * (strip.bottom - strip.top)) << "DOF " << i;
  }

  // In d3's panel, the command's peak (t = 0.5 s) and the measurement's (kLag later): the mean
  // column of each trace's topmost row.
  const PlotRect d3 = JointsPanelRect(2);
  const auto peak_column = [&](const PlotRgb& rgb) {
    for (int row = d3.top; row <= d3.bottom; ++row) {
      double sum = 0.0;
      int n = 0;
      for (int col = d3.left; col <= d3.right; ++col) {
        if (Is(p.joints, row, col, rgb)) {
          sum += col;
          ++n;
        }
      }
      if (n > 0) return sum / n;
    }
    return std::numeric_limits<double>::quiet_NaN();
  };
  const double command_peak = peak_column(kPlotCommandRgb);
  const double measured_peak = peak_column(kPlotMeasuredRgb);
  EXPECT_NEAR(command_peak, axis.Column(0.5), 3.0);
  EXPECT_NEAR(measured_peak - command_peak, kLag / (axis.t1 - axis.t0) * (axis.right - axis.left),
              3.0);
}

TEST(RunPlots, TheTipErrorLiesAboveTheBoundOnlyAfterTheStep) {
  const SyntheticRun run = Synthetic();
  const Pictures p = Write(run, "run_plots_tip");
  const RunPlotTimeAxis axis = RunPlotTimeAxisFor(run.samples, run.events);
  const PlotRect r = TipErrorRect();

  // The bound: the row with the most pixels of its colour (a dashed line across the plot).
  int bound_row = -1, most = 0;
  for (int row = r.top; row <= r.bottom; ++row) {
    int n = 0;
    for (int col = r.left; col <= r.right; ++col) n += Is(p.tip, row, col, kPlotBoundRgb) ? 1 : 0;
    if (n > most) {
      most = n;
      bound_row = row;
    }
  }
  ASSERT_GT(most, (r.right - r.left) / 2);

  const int step = axis.Column(kStepTime);
  double before = 0.0, after = 0.0;  // the trace's mean row on either side
  int n_before = 0, n_after = 0;
  for (int col = r.left; col <= r.right; ++col) {
    int above = 0, below = 0;
    for (int row = r.top; row <= r.bottom; ++row) {
      if (!Is(p.tip, row, col, kPlotTipErrorRgb)) continue;
      (row < bound_row ? above : below) += 1;
      if (col < step - 2) {
        before += row;
        ++n_before;
      } else if (col > step + 2) {
        after += row;
        ++n_after;
      }
    }
    if (col < step - 1) {
      EXPECT_EQ(above, 0) << "column " << col;
      EXPECT_GT(below, 0) << "column " << col;
    } else if (col > step + 1) {
      EXPECT_GT(above, 0) << "column " << col;
      EXPECT_EQ(below, 0) << "column " << col;
    }
  }
  // The value axis is linear: 50 µm lies 4/7 of the way from the 10 µm trace to the 80 µm one.
  ASSERT_GT(n_before, 0);
  ASSERT_GT(n_after, 0);
  before /= n_before;
  after /= n_after;
  EXPECT_NEAR(bound_row, before + 4.0 / 7.0 * (after - before), 2.0);
}

TEST(RunPlots, EventsAreVerticalLinesAtTheirTimesInEveryPlot) {
  const SyntheticRun run = Synthetic();
  const Pictures p = Write(run, "run_plots_events");
  const RunPlotTimeAxis axis = RunPlotTimeAxisFor(run.samples, run.events);
  std::vector<std::pair<const cv::Mat*, PlotRect>> plots = {{&p.tip, TipErrorRect()}};
  for (int i = 0; i < kRunPlotArmDofs; ++i) {
    plots.emplace_back(&p.joints, JointsPanelRect(i));
    plots.emplace_back(&p.joints, JointsErrorRect(i));
  }
  for (const auto& [image, r] : plots) {
    for (const auto& [t, rgb] :
         {std::pair{kFaultTime, kPlotFaultEventRgb}, std::pair{kRetractionTime, kPlotOtherEventRgb},
          std::pair{0.0, kPlotPhaseEventRgb}}) {
      const int x = axis.Column(t);
      // Most of the column (traces cross it), and nowhere else.
      EXPECT_GT(CountInColumn(*image, r, x, rgb), 0.75 * (r.bottom - r.top + 1))
          << "t = " << t << " in rows " << r.top << "-" << r.bottom;
      for (int col = r.left; col <= r.right; ++col) {
        if (col != x) {
          ASSERT_EQ(CountInColumn(*image, r, col, rgb), 0) << "t = " << t;
        }
      }
    }
  }
}

TEST(RunPlots, ALongRunIsDrawnAsEachColumnsLeastAndGreatestValue) {
  // 400 s at 1 kHz, d3 a 5 Hz sine: every pixel column (≈ 0.28 s) holds more than a period, so
  // every column must reach both extremes; the tip error zero but for a single 1 ms spike.
  constexpr int kSamples = 400000;
  constexpr double kSpikeTime = 123.457;  // [s]
  SyntheticRun run;
  run.samples.resize(kSamples);
  run.tip_error.assign(kSamples, 0.0);
  for (int k = 0; k < kSamples; ++k) {
    RecordSample& s = run.samples[static_cast<std::size_t>(k)];
    s.t = kPeriod * k;
    s.command[2] = 10e-3 + 1e-3 * std::sin(2.0 * std::numbers::pi * 5.0 * s.t);
    s.measured[2] = s.command[2];
  }
  const auto spike = static_cast<std::size_t>(std::lround(kSpikeTime / kPeriod));
  run.tip_error[spike] = 200e-6;
  const Pictures p = Write(run, "run_plots_long");
  const RunPlotTimeAxis axis = RunPlotTimeAxisFor(run.samples, run.events);

  const PlotRect d3 = JointsPanelRect(2);
  for (int col = d3.left; col <= d3.right; ++col) {
    int top = d3.bottom, bottom = d3.top;
    for (int row = d3.top; row <= d3.bottom; ++row) {
      if (!Is(p.joints, row, col, kPlotMeasuredRgb)) continue;
      top = std::min(top, row);
      bottom = std::max(bottom, row);
    }
    // The ±1 mm swing spans 1/1.12 of the panel (the scale's margins are 6% each side).
    ASSERT_GT(bottom - top, 0.85 * (d3.bottom - d3.top)) << "column " << col;
  }

  // The spike (200 µm, four times the bound) reaches the upper part of the plot at its column.
  const PlotRect r = TipErrorRect();
  const int x = axis.Column(run.samples[spike].t);
  int highest = r.bottom;
  for (int col = x - 1; col <= x + 1; ++col) {
    for (int row = r.top; row <= r.bottom; ++row) {
      if (Is(p.tip, row, col, kPlotTipErrorRgb)) highest = std::min(highest, row);
    }
  }
  EXPECT_LT(highest, r.top + 0.2 * (r.bottom - r.top));
}

TEST(RunPlots, AConstantSignalIsDrawnMidPanelAndNonFiniteValuesAreSkipped) {
  SyntheticRun run = Synthetic();
  constexpr double kGapFrom = 0.8, kGapTo = 1.0;  // [s] d3 not finite
  for (std::size_t k = 0; k < run.samples.size(); ++k) {
    RecordSample& s = run.samples[k];
    s.command[3] = s.measured[3] = 0.3;  // θ4 held
    if (s.t >= kGapFrom && s.t < kGapTo) {
      s.command[2] = s.measured[2] = std::numeric_limits<double>::quiet_NaN();
      run.tip_error[k] = std::numeric_limits<double>::infinity();
    }
  }
  run.samples[100].t = std::numeric_limits<double>::quiet_NaN();
  run.events.push_back({std::numeric_limits<double>::quiet_NaN(), "phase", "never"});
  const Pictures p = Write(run, "run_plots_constant");
  const RunPlotTimeAxis axis = RunPlotTimeAxisFor(run.samples, run.events);
  EXPECT_DOUBLE_EQ(axis.t0, 0.0);

  const PlotRect theta4 = JointsPanelRect(3);
  const int middle = (theta4.top + theta4.bottom) / 2;
  EXPECT_GE(Count(p.joints, theta4, kPlotMeasuredRgb), theta4.right - theta4.left + 1);
  for (int row = theta4.top; row <= theta4.bottom; ++row) {
    if (std::abs(row - middle) <= 1) continue;
    for (int col = theta4.left; col <= theta4.right; ++col) {
      ASSERT_FALSE(Is(p.joints, row, col, kPlotMeasuredRgb)) << row << ", " << col;
    }
  }
  // Nothing drawn in the gap, nor joined across it (the command's 3 px line reaches 2 columns
  // past its last sample).
  for (int col = axis.Column(kGapFrom) + 3; col <= axis.Column(kGapTo) - 3; ++col) {
    EXPECT_EQ(CountInColumn(p.joints, JointsPanelRect(2), col, kPlotMeasuredRgb), 0) << col;
    EXPECT_EQ(CountInColumn(p.joints, JointsPanelRect(2), col, kPlotCommandRgb), 0) << col;
    EXPECT_EQ(CountInColumn(p.tip, TipErrorRect(), col, kPlotTipErrorRgb), 0) << col;
  }
}

TEST(RunPlots, ASingleSampleIsDrawn) {
  SyntheticRun run;
  run.samples.resize(1);
  run.samples[0].t = 3.0;
  run.tip_error = {20e-6};
  const Pictures p = Write(run, "run_plots_single");
  const RunPlotTimeAxis axis = RunPlotTimeAxisFor(run.samples, run.events);
  EXPECT_LT(axis.t0, 3.0);
  EXPECT_GT(axis.t1, 3.0);
  EXPECT_GT(CountInColumn(p.tip, TipErrorRect(), axis.Column(3.0), kPlotTipErrorRgb), 0);
}

TEST(RunPlots, BadInputThrowsSayingWhat) {
  const std::filesystem::path dir = test::TempDir("run_plots_bad");
  EXPECT_THAT([&] { (void)WriteRunPlots({}, {}, {}, dir); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("no samples")));
  const SyntheticRun run = Synthetic();
  EXPECT_THAT([&] { (void)WriteRunPlots(run.samples, run.events, {1e-6}, dir); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("1 tip errors for 2000 samples")));
  EXPECT_THAT([&] { (void)WriteRunPlots(run.samples, run.events, run.tip_error, dir, 0.0); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("tip_bound 0")));
  std::vector<RecordSample> timeless(3);
  for (RecordSample& s : timeless) s.t = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THAT(
      [&] {
        (void)WriteRunPlots(timeless, {}, {0.0, 0.0, 0.0}, dir);
      },
      ThrowsMessage<std::invalid_argument>(HasSubstr("finite time")));
  EXPECT_FALSE(std::filesystem::exists(dir / "joints.png"));
}

}  // namespace
}  // namespace sclera
