#pragma once

#include <array>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include <Eigen/Core>

namespace sclera {

/// The degrees of freedom a run records, in order: the arm's joints θ1 θ2 d3 θ4 d5, then the
/// stage's x y z. Their columns are `<name>_cmd_<unit>` and `<name>_meas_<unit>`.
inline constexpr int kRecordDofs = 8;
/// "theta1", "theta2", "d3", "theta4", "d5", "stage_x", "stage_y", "stage_z".
[[nodiscard]] std::string_view RecordDofName(int i);
/// "deg" for the revolute joints, "mm" for the others.
[[nodiscard]] std::string_view RecordDofUnit(int i);
/// A DOF's SI value (rad or m) in its record unit, and back.
[[nodiscard]] double RecordDofToFile(int i, double value);
[[nodiscard]] double RecordDofFromFile(int i, double value);

/// One control cycle as recorded (SI: rad, m, s).
struct RecordSample {
  double t = 0.0;  ///< since the run began [s]
  std::array<double, kRecordDofs> command{}, measured{};
  Eigen::Vector3d p_M_tip = Eigen::Vector3d::Zero();  ///< the measured tip in M
};

/// Something that happened in a run: a phase began, a fault was detected, the operator paused.
struct RecordEvent {
  double t = 0.0;
  std::string kind;
  std::string detail;
};

/// What the `runs` table says of the run.
struct RunInfo {
  std::string task;         ///< the task file (its path as given)
  std::string versions;     ///< sclera's version and the libraries'
  std::string calibration;  ///< the calibration file, or "nominal"
  std::string started_utc;  ///< ISO 8601; empty: now
  std::string ended_utc;    ///< empty while the run goes
  std::string outcome;      ///< "running" until it ends: "completed" | "aborted"
  std::string reason;       ///< why it was aborted
};

/// The run record, a SQLite database in WAL mode: tables `samples` (t_s, each DOF's command
/// and measurement with its unit in the column's name, the measured tip in M: tip_x_mm …),
/// `events` (t_s, kind, detail) and `runs` (task, versions, calibration, start and end,
/// outcome, reason). Every Commit() is one transaction, synchronous in full: once it returns,
/// its rows survive the process being killed (and the machine losing power). Single-threaded;
/// RunRecorder writes one from its own thread as a run goes.
class RunRecord {
 public:
  /// Creates the database at `path` (which must not exist) and its run.
  /// @throws std::runtime_error when the file exists or cannot be written.
  static std::unique_ptr<RunRecord> Create(const std::filesystem::path& path, const RunInfo& info);
  ~RunRecord();
  RunRecord(const RunRecord&) = delete;
  RunRecord& operator=(const RunRecord&) = delete;

  /// Rows for the next transaction (prepared statements; no row is visible until Commit()).
  void Add(const RecordSample& sample);
  void Add(const RecordEvent& event);
  /// Commits the rows added since the last commit.
  /// @throws std::runtime_error when SQLite fails (disk full, say).
  void Commit();
  /// Writes the run's end (now), outcome and reason, and commits.
  void Finish(std::string_view outcome, std::string_view reason);

  [[nodiscard]] const std::filesystem::path& path() const { return path_; }

 private:
  struct Db;
  RunRecord(std::filesystem::path path, std::unique_ptr<Db> db);
  std::filesystem::path path_;
  std::unique_ptr<Db> db_;
  bool in_transaction_ = false;
};

/// Writes a run record as the run goes, from its own thread: the control loop hands each
/// cycle's sample to Push(), which copies it into a preallocated lock-free queue (no
/// allocation, no lock, no system call), and the writer commits what has arrived at least every
/// `commit_period` (one transaction each). When the queue is full (the disk stalled for
/// `capacity` cycles) the sample is dropped and counted, and the record says so when the run
/// ends: nothing is lost silently.
class RunRecorder {
 public:
  /// @throws std::runtime_error as RunRecord::Create does.
  RunRecorder(const std::filesystem::path& path, const RunInfo& info,
              std::chrono::milliseconds commit_period = std::chrono::milliseconds(50),
              std::size_t capacity = 1 << 16);
  /// Finishes as "aborted" ("the recorder was closed before the run ended") if Finish() was
  /// not called.
  ~RunRecorder();
  RunRecorder(const RunRecorder&) = delete;
  RunRecorder& operator=(const RunRecorder&) = delete;

  /// From the control loop: false (and counted) when the queue is full. Wait-free.
  bool Push(const RecordSample& sample) noexcept;
  /// From a loop that is not paced in real time (a simulation run as fast as possible): waits
  /// while the queue is full, so that nothing is dropped however fast the loop runs.
  void PushWaiting(const RecordSample& sample) noexcept;
  /// From the control loop: `kind` and `detail` are cut to 31 and 223 characters. Wait-free.
  bool PushEvent(double t, std::string_view kind, std::string_view detail) noexcept;
  /// Drains the queues, writes the run's end and commits; joins the writer. Idempotent.
  /// @throws std::runtime_error when the writer failed (its error).
  void Finish(std::string_view outcome, std::string_view reason = {});

  /// Samples committed so far (for progress and tests).
  [[nodiscard]] std::int64_t committed_samples() const { return committed_samples_.load(); }
  [[nodiscard]] std::int64_t dropped() const { return dropped_.load(); }
  [[nodiscard]] const std::filesystem::path& path() const { return record_->path(); }

 private:
  struct Queues;
  void Write();
  void Drain();
  std::unique_ptr<RunRecord> record_;
  std::unique_ptr<Queues> queues_;
  std::chrono::milliseconds period_;
  std::atomic<bool> stop_{false};
  std::mutex wake_mutex_;  // the writer waits a period, or until Finish() wakes it
  std::condition_variable wake_;
  std::atomic<std::int64_t> committed_samples_{0}, dropped_{0};
  std::string error_;  // the writer's failure, read after the join
  std::thread writer_;
  bool finished_ = false;
};

/// A run record read back (for `sclera record show` and export).
struct RunRecordSummary {
  RunInfo run;
  std::int64_t samples = 0;
  double first_t = 0.0, last_t = 0.0;  ///< [s]
  /// Of the recorded samples: the largest distance between consecutive ones' times [s] (a
  /// gap shows a lost stretch) and the most a command and its measurement differ per DOF
  /// (SI).
  double largest_step = 0.0;
  std::array<double, kRecordDofs> max_tracking_error{};
  std::vector<RecordEvent> events;
  std::string integrity;  ///< PRAGMA integrity_check: "ok" when sound
};
/// Opens a record read-only.
/// @throws std::runtime_error when it is not a run record (naming the file and what is wrong).
[[nodiscard]] RunRecordSummary ReadRunRecord(const std::filesystem::path& path);
/// Every sample, in time order.
[[nodiscard]] std::vector<RecordSample> ReadRecordSamples(const std::filesystem::path& path);
/// Writes `samples.csv`, `events.csv` and `run.csv` (units in the column names) into `dir`;
/// returns the number of samples written.
std::int64_t ExportRunRecord(const std::filesystem::path& path, const std::filesystem::path& dir);

}  // namespace sclera
