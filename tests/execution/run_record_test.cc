#include "engine/execution/run_record.h"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "tests/support/test_data.h"

namespace sclera {
namespace {

// Sample k of a synthetic run: every value a known function of k, so that a row read back can
// be checked against what was written.
RecordSample Synthetic(std::int64_t k) {
  RecordSample s;
  s.t = 1e-3 * static_cast<double>(k);
  for (int i = 0; i < kRecordDofs; ++i) {
    s.command[static_cast<std::size_t>(i)] = 1e-3 * std::sin(0.01 * static_cast<double>(k) + i);
    s.measured[static_cast<std::size_t>(i)] = s.command[static_cast<std::size_t>(i)] - 1e-6 * i;
  }
  s.p_M_tip = Eigen::Vector3d(1e-3, 2e-3, 3e-3 + 1e-7 * static_cast<double>(k));
  return s;
}

TEST(RunRecord, ReadsBackWhatWasWrittenWithUnitsInTheColumns) {
  const std::filesystem::path dir = test::TempDir("run_record_roundtrip");
  const std::filesystem::path file = dir / "run.sqlite";
  {
    RunInfo info;
    info.task = "task.yaml";
    info.versions = "sclera test";
    info.calibration = "nominal";
    RunRecorder recorder(file, info);
    recorder.PushEvent(0.0, "phase", "approach");
    for (std::int64_t k = 0; k < 2500; ++k) ASSERT_TRUE(recorder.Push(Synthetic(k)));
    recorder.PushEvent(2.4995, "fault", "heartbeat lost on theta2, with a comma");
    recorder.Finish("aborted", "heartbeat");
    EXPECT_EQ(recorder.committed_samples(), 2500);
    EXPECT_EQ(recorder.dropped(), 0);
  }
  const RunRecordSummary r = ReadRunRecord(file);
  EXPECT_EQ(r.integrity, "ok");
  EXPECT_EQ(r.run.task, "task.yaml");
  EXPECT_EQ(r.run.outcome, "aborted");
  EXPECT_EQ(r.run.reason, "heartbeat");
  EXPECT_THAT(r.run.started_utc, ::testing::MatchesRegex("[0-9]{4}-[0-9]{2}-[0-9]{2}T.*Z"));
  EXPECT_FALSE(r.run.ended_utc.empty());
  EXPECT_EQ(r.samples, 2500);
  EXPECT_NEAR(r.last_t, 2.499, 1e-12);
  EXPECT_NEAR(r.largest_step, 1e-3, 1e-12);
  // Command minus measurement was i µm (mm) or i µrad in every row.
  for (int i = 0; i < kRecordDofs; ++i) EXPECT_NEAR(r.max_tracking_error[i], 1e-6 * i, 1e-12);
  ASSERT_EQ(r.events.size(), 2u);
  EXPECT_EQ(r.events[1].kind, "fault");

  const std::vector<RecordSample> back = ReadRecordSamples(file);
  ASSERT_EQ(back.size(), 2500u);
  for (std::int64_t k = 0; k < 2500; k += 499) {
    const RecordSample want = Synthetic(k);
    EXPECT_DOUBLE_EQ(back[k].t, want.t);
    for (std::size_t i = 0; i < kRecordDofs; ++i) {
      EXPECT_NEAR(back[k].command[i], want.command[i], 1e-15);
      EXPECT_NEAR(back[k].measured[i], want.measured[i], 1e-15);
    }
    EXPECT_NEAR((back[k].p_M_tip - want.p_M_tip).norm(), 0.0, 1e-15);
  }

  // The export: units in the names; the detail with its comma quoted.
  EXPECT_EQ(ExportRunRecord(file, dir / "csv"), 2500);
  std::ifstream samples(dir / "csv" / "samples.csv");
  std::string header;
  std::getline(samples, header);
  EXPECT_THAT(header, ::testing::StartsWith("t_s,theta1_cmd_deg,theta1_meas_deg,theta2_cmd_deg"));
  EXPECT_THAT(header, ::testing::HasSubstr("d3_cmd_mm,d3_meas_mm"));
  EXPECT_THAT(header, ::testing::EndsWith("tip_x_mm,tip_y_mm,tip_z_mm"));
  std::string row;
  std::getline(samples, row);
  EXPECT_THAT(row, ::testing::StartsWith("0,"));
  std::ifstream events(dir / "csv" / "events.csv");
  std::string all((std::istreambuf_iterator<char>(events)), std::istreambuf_iterator<char>());
  EXPECT_THAT(all, ::testing::HasSubstr("\"heartbeat lost on theta2, with a comma\""));
}

TEST(RunRecord, RefusesToOverwriteAndNamesWhatIsNotARecord) {
  const std::filesystem::path dir = test::TempDir("run_record_errors");
  { RunRecorder recorder(dir / "a.sqlite", RunInfo{}); }  // closed unfinished: "aborted"
  EXPECT_EQ(ReadRunRecord(dir / "a.sqlite").run.outcome, "aborted");
  EXPECT_THAT([&] { RunRecorder again(dir / "a.sqlite", RunInfo{}); },
              ::testing::ThrowsMessage<std::runtime_error>(::testing::HasSubstr("exists already")));
  EXPECT_THAT(
      [&] { (void)ReadRunRecord(dir / "missing.sqlite"); },
      ::testing::ThrowsMessage<std::runtime_error>(::testing::HasSubstr("no such run record")));
  std::ofstream(dir / "text.sqlite") << "not a database at all, just text\n";
  EXPECT_THROW((void)ReadRunRecord(dir / "text.sqlite"), std::runtime_error);
}

// A full queue drops the sample and counts it, and the record's end says how many were lost.
TEST(RunRecord, AFullQueueIsCountedAndSaid) {
  const std::filesystem::path file = test::TempDir("run_record_full") / "run.sqlite";
  RunRecorder recorder(file, RunInfo{}, std::chrono::milliseconds(1000), 64);
  int refused = 0;
  for (std::int64_t k = 0; k < 200; ++k) refused += recorder.Push(Synthetic(k)) ? 0 : 1;
  recorder.Finish("completed");
  EXPECT_GT(refused, 0);
  EXPECT_EQ(recorder.dropped(), refused);
  const RunRecordSummary r = ReadRunRecord(file);
  EXPECT_EQ(r.samples + refused, 200);
  EXPECT_THAT(r.run.reason, ::testing::HasSubstr(std::to_string(refused) + " record rows dropped"));
}

// A child process records a run at 1 kHz pace (as fast as it can, in fact) and reports each
// commit's sample count on a pipe; it is killed with SIGKILL at a random moment. The database
// then opens, passes PRAGMA integrity_check, and holds every sample of every commit reported
// before the kill, in order and without a gap (each row's values are those written).
TEST(RunRecord, SurvivesKillNineAtAnyMomentWithEveryCommittedBatch) {
  std::mt19937_64 rng(7);
  for (int trial = 0; trial < 6; ++trial) {
    const std::filesystem::path file =
        test::TempDir("run_record_kill") / ("run_" + std::to_string(trial) + ".sqlite");
    std::filesystem::remove(file);
    std::filesystem::remove(file.string() + "-wal");
    std::filesystem::remove(file.string() + "-shm");
    int fds[2];
    ASSERT_EQ(::pipe(fds), 0);
    const pid_t child = ::fork();
    ASSERT_GE(child, 0);
    if (child == 0) {
      ::close(fds[0]);
      try {
        RunInfo info;
        info.task = "kill";
        RunRecorder recorder(file, info, std::chrono::milliseconds(5));
        std::int64_t reported = 0;
        for (std::int64_t k = 0;; ++k) {
          while (!recorder.Push(Synthetic(k))) std::this_thread::yield();
          if (k % 64 == 0) std::this_thread::sleep_for(std::chrono::microseconds(200));
          const std::int64_t done = recorder.committed_samples();
          if (done != reported) {
            reported = done;
            if (::write(fds[1], &done, sizeof done) != sizeof done) ::_exit(3);
          }
        }
      } catch (...) {
        ::_exit(2);
      }
    }
    ::close(fds[1]);
    std::this_thread::sleep_for(
        std::chrono::milliseconds(std::uniform_int_distribution<int>(80, 400)(rng)));
    ASSERT_EQ(::kill(child, SIGKILL), 0);
    int status = 0;
    ASSERT_EQ(::waitpid(child, &status, 0), child);
    ASSERT_TRUE(WIFSIGNALED(status)) << "the child ended on its own: " << status;
    std::int64_t committed = 0, value = 0;
    while (::read(fds[0], &value, sizeof value) == sizeof value) committed = value;
    ::close(fds[0]);
    ASSERT_GT(committed, 0) << "trial " << trial << ": nothing was committed before the kill";

    const RunRecordSummary r = ReadRunRecord(file);
    EXPECT_EQ(r.integrity, "ok") << "trial " << trial;
    EXPECT_EQ(r.run.outcome, "running");
    EXPECT_GE(r.samples, committed) << "trial " << trial;
    const std::vector<RecordSample> back = ReadRecordSamples(file);
    ASSERT_EQ(static_cast<std::int64_t>(back.size()), r.samples);
    for (std::size_t k = 0; k < back.size(); ++k) {
      const RecordSample want = Synthetic(static_cast<std::int64_t>(k));
      ASSERT_DOUBLE_EQ(back[k].t, want.t) << "trial " << trial << ", row " << k;
      ASSERT_NEAR(back[k].command[2], want.command[2], 1e-15);
    }
    RecordProperty("committed_" + std::to_string(trial), static_cast<int>(committed));
  }
}

}  // namespace
}  // namespace sclera
