#include "tasks/faults.h"

#include <numbers>
#include <random>
#include <regex>
#include <stdexcept>
#include <string>

#include <gtest/gtest.h>

namespace sclera {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

// The message ParseInjectOption throws for `value` ("accepted" when it does not).
std::string Message(const std::string& value) {
  try {
    (void)ParseInjectOption(value);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "accepted";
}

void ExpectMessage(const std::string& value, const std::string& pattern) {
  const std::string m = Message(value);
  EXPECT_TRUE(std::regex_search(m, std::regex(pattern))) << value << " -> " << m;
}

TEST(InjectOption, ReadsEachKindOnItsTarget) {
  EXPECT_EQ(ParseInjectOption("drive_loss:theta2@1.5"),
            (FaultSpec{FaultKind::kDriveLoss, 1, 1.5, std::nullopt}));
  EXPECT_EQ(ParseInjectOption("heartbeat_stop:d5@0"),
            (FaultSpec{FaultKind::kHeartbeatStop, 4, 0.0, std::nullopt}));
  EXPECT_EQ(ParseInjectOption("stale_data:theta1@2"),
            (FaultSpec{FaultKind::kStaleData, 0, 2.0, std::nullopt}));
  EXPECT_EQ(ParseInjectOption("tracking_error:theta4@0.25"),
            (FaultSpec{FaultKind::kTrackingError, 3, 0.25, std::nullopt}));
  EXPECT_EQ(ParseInjectOption("stage_fault:stage@3"),
            (FaultSpec{FaultKind::kStageFault, FaultSpec::kStageTarget, 3.0, std::nullopt}));
  EXPECT_EQ(ParseInjectOption("latency_spike:bus@2"),
            (FaultSpec{FaultKind::kLatencySpike, FaultSpec::kBusTarget, 2.0, std::nullopt}));
  EXPECT_EQ(ParseInjectOption("encoder_jump:d3@1.5"),
            (FaultSpec{FaultKind::kEncoderJump, 2, 1.5, std::nullopt}));
}

TEST(InjectOption, ReadsAMagnitudeInItsUnitsIntoSI) {
  const FaultSpec jump = ParseInjectOption("encoder_jump:d3@1.5:0.05mm");
  ASSERT_TRUE(jump.magnitude.has_value());
  EXPECT_NEAR(*jump.magnitude, 50e-6, 1e-18);
  const FaultSpec turn = ParseInjectOption("encoder_jump:theta1@2:-0.5deg");
  ASSERT_TRUE(turn.magnitude.has_value());
  EXPECT_NEAR(*turn.magnitude, -0.5 * kDeg, 1e-15);
  const FaultSpec spike = ParseInjectOption("latency_spike:bus@2:8ms");
  ASSERT_TRUE(spike.magnitude.has_value());
  EXPECT_NEAR(*spike.magnitude, 8e-3, 1e-15);
  // A space between number and unit is fine too (quoted on the command line).
  EXPECT_EQ(ParseInjectOption("latency_spike:bus@2:8 ms"), spike);
}

TEST(InjectOption, ABadValueSaysWhatWasExpected) {
  EXPECT_EQ(Message("heartbeat_stop:elbow@1"),
            "--inject 'heartbeat_stop:elbow@1': 'elbow' is not a joint; expected theta1, theta2, "
            "d3, theta4 or d5");
  const std::string form =
      R"(expected KIND:JOINT@TIME_S\[:MAGNITUDE\], e\.g\. drive_loss:theta2@1\.5)";
  ExpectMessage("drive_loss", "^--inject 'drive_loss': " + form);
  ExpectMessage("drive_loss:theta1", "^--inject 'drive_loss:theta1': " + form);
  ExpectMessage("drive_loss@1:theta1", "^--inject 'drive_loss@1:theta1': " + form);
  ExpectMessage("", "^--inject '': " + form);
  ExpectMessage("drive_los:theta1@1",
                R"(^--inject 'drive_los:theta1@1': 'drive_los' is not a fault kind; expected )"
                R"(drive_loss, heartbeat_stop, stale_data, encoder_jump, tracking_error, )"
                R"(stage_fault or latency_spike$)");
  // A joint fault on the stage or the bus, a stage or bus fault on a joint.
  ExpectMessage("drive_loss:stage@1",
                R"(^--inject 'drive_loss:stage@1': 'stage' is not a joint \(drive_loss acts on )"
                R"(a joint drive\); expected theta1, theta2, d3, theta4 or d5$)");
  ExpectMessage("encoder_jump:bus@1", R"('bus' is not a joint \(encoder_jump acts on)");
  ExpectMessage("stage_fault:d3@1",
                R"(^--inject 'stage_fault:d3@1': 'd3' is not the stage; stage_fault acts on the )"
                R"(XYZ stage: expected stage$)");
  ExpectMessage("latency_spike:theta1@1",
                R"(^--inject 'latency_spike:theta1@1': 'theta1' is not the bus; latency_spike )"
                R"(acts on the bus: expected bus$)");
  ExpectMessage("stage_fault:Stage@1", R"('Stage' is not the stage)");  // names are exact
  // The time: seconds as a plain number, not before the start.
  const std::string time = R"(expected the seconds from the start of execution as a plain )"
                           R"(number, at least 0 \(e\.g\. 2\.5\)$)";
  ExpectMessage("drive_loss:theta1@soon",
                R"(^--inject 'drive_loss:theta1@soon': 'soon' is not a time; )" + time);
  ExpectMessage("drive_loss:theta1@2.5s", R"('2\.5s' is not a time; )" + time);
  ExpectMessage("drive_loss:theta1@", R"('' is not a time; )" + time);
  ExpectMessage("drive_loss:theta1@inf", R"('inf' is not a time; )" + time);
  ExpectMessage("drive_loss:theta1@nan", R"('nan' is not a time; )" + time);
  ExpectMessage("drive_loss:theta1@-1",
                R"(^--inject 'drive_loss:theta1@-1': '-1' is before the start; )" + time);
  // The magnitude: only where it means something, of the right dimension, in range.
  ExpectMessage("drive_loss:theta1@1:5ms",
                R"(^--inject 'drive_loss:theta1@1:5ms': drive_loss takes no magnitude; expected )"
                R"(drive_loss:theta1@TIME_S$)");
  ExpectMessage("stage_fault:stage@1:1mm",
                R"(stage_fault takes no magnitude; expected stage_fault:stage@TIME_S$)");
  ExpectMessage("encoder_jump:d3@1:5deg",
                R"(^--inject 'encoder_jump:d3@1:5deg': encoder_jump's magnitude on d3: '5deg' is )"
                R"(an angle \(deg, rad, mrad\), expected a length \(m, mm, um, nm\)$)");
  ExpectMessage("encoder_jump:theta2@1:0.1mm",
                R"(encoder_jump's magnitude on theta2: '0\.1mm' is a length .*, expected an )"
                R"(angle \(deg, rad, mrad\)$)");
  ExpectMessage(
      "encoder_jump:theta2@1:500",
      R"(encoder_jump's magnitude on theta2: '500' is a plain number, expected an angle)");
  ExpectMessage("encoder_jump:theta1@1:0deg",
                R"(encoder_jump's magnitude on theta1 is 0 deg, expected a nonzero jump of at )"
                R"(most 360 deg either way$)");
  ExpectMessage("encoder_jump:d3@1:-150mm",
                R"(encoder_jump's magnitude on d3 is -150 mm, expected a nonzero jump of at most )"
                R"(100 mm either way$)");
  ExpectMessage("encoder_jump:d3@1:", R"(encoder_jump's magnitude on d3: '': empty)");
  ExpectMessage("latency_spike:bus@1:5mm",
                R"(latency_spike's duration: '5mm' is a length .*, expected a time)");
  ExpectMessage("latency_spike:bus@1:20s",
                R"(^--inject 'latency_spike:bus@1:20s': latency_spike's duration is 20000 ms, )"
                R"(expected a duration above 0 and at most 10 s$)");
  ExpectMessage("latency_spike:bus@1:0ms", R"(duration is 0 ms, expected a duration above 0)");
}

TEST(InjectOption, ItsPrintedFormReadsBackAsTheSameFault) {
  // What a user typed prints as typed.
  for (const std::string typed :
       {"drive_loss:theta2@1.5", "encoder_jump:d3@1.5:0.05mm", "latency_spike:bus@2:8ms",
        "encoder_jump:theta1@0:-2.5deg", "stage_fault:stage@3", "latency_spike:bus@0.001"}) {
    EXPECT_EQ(ToString(ParseInjectOption(typed)), typed);
  }
  // Any fault reads back exactly from its printed form.
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> time(0.0, 100.0), unit(0.0, 1.0);
  for (int i = 0; i < 500; ++i) {
    FaultSpec spec;
    spec.kind = static_cast<FaultKind>(i % 7);
    spec.t = time(rng);
    if (spec.kind == FaultKind::kStageFault) {
      spec.target = FaultSpec::kStageTarget;
    } else if (spec.kind == FaultKind::kLatencySpike) {
      spec.target = FaultSpec::kBusTarget;
      spec.magnitude = 1e-4 + unit(rng);
    } else {
      spec.target = (i / 7) % 5;
      if (spec.kind == FaultKind::kEncoderJump) {
        spec.magnitude = (unit(rng) - 0.5) * (spec.target == 2 ? 0.1 : 6.0);
      }
    }
    const std::string text = ToString(spec);
    EXPECT_EQ(ParseInjectOption(text), spec) << text;
  }
}

TEST(InjectOption, KindsAndTargetsHaveTheirNames) {
  for (int k = 0; k < 7; ++k) {
    const auto kind = static_cast<FaultKind>(k);
    EXPECT_EQ(FaultKindFromString(ToString(kind)), kind);
  }
  EXPECT_FALSE(FaultKindFromString("Drive_Loss").has_value());
  EXPECT_EQ(FaultTargetName(2), "d3");
  EXPECT_EQ(FaultTargetName(FaultSpec::kStageTarget), "stage");
  EXPECT_EQ(FaultTargetName(FaultSpec::kBusTarget), "bus");
}

}  // namespace
}  // namespace sclera
