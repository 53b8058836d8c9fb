#include "engine/execution/run_record.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <ctime>
#include <fstream>
#include <numbers>
#include <stdexcept>

#include <fmt/chrono.h>
#include <fmt/format.h>
#include <sqlite3.h>
#include <boost/lockfree/spsc_queue.hpp>

namespace sclera {
namespace {

constexpr std::array<std::string_view, kRecordDofs> kDofNames = {
    "theta1", "theta2", "d3", "theta4", "d5", "stage_x", "stage_y", "stage_z"};
constexpr std::array<bool, kRecordDofs> kRevolute = {true,  true,  false, true,
                                                     false, false, false, false};

std::string NowUtc() {
  const std::time_t now = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  return fmt::format("{:%Y-%m-%dT%H:%M:%SZ}", fmt::gmtime(now));
}

// The samples table's columns after t_s, in order.
std::vector<std::string> SampleColumns() {
  std::vector<std::string> c;
  for (int i = 0; i < kRecordDofs; ++i) {
    c.push_back(fmt::format("{}_cmd_{}", RecordDofName(i), RecordDofUnit(i)));
    c.push_back(fmt::format("{}_meas_{}", RecordDofName(i), RecordDofUnit(i)));
  }
  for (const char* axis : {"x", "y", "z"}) c.push_back(fmt::format("tip_{}_mm", axis));
  return c;
}

std::string Message(sqlite3* db) { return db != nullptr ? sqlite3_errmsg(db) : "out of memory"; }

// A fixed-size event, so that the control loop queues it without allocating.
struct EventSlot {
  double t = 0.0;
  std::array<char, 32> kind{};
  std::array<char, 224> detail{};
};

void CopyCut(std::string_view from, char* to, std::size_t size) {
  const std::size_t n = std::min(from.size(), size - 1);
  std::memcpy(to, from.data(), n);
  to[n] = '\0';
}

}  // namespace

std::string_view RecordDofName(int i) { return kDofNames.at(static_cast<std::size_t>(i)); }
std::string_view RecordDofUnit(int i) {
  return kRevolute.at(static_cast<std::size_t>(i)) ? "deg" : "mm";
}
double RecordDofToFile(int i, double value) {
  return kRevolute.at(static_cast<std::size_t>(i)) ? value * 180.0 / std::numbers::pi : value * 1e3;
}
double RecordDofFromFile(int i, double value) {
  return kRevolute.at(static_cast<std::size_t>(i)) ? value * std::numbers::pi / 180.0
                                                   : value * 1e-3;
}

// ---------------------------------------------------------------------------------------------
// RunRecord

struct RunRecord::Db {
  sqlite3* db = nullptr;
  sqlite3_stmt* sample = nullptr;
  sqlite3_stmt* event = nullptr;
  ~Db() {
    sqlite3_finalize(sample);
    sqlite3_finalize(event);
    sqlite3_close(db);
  }
  void Exec(const std::string& sql, const std::filesystem::path& path) const {
    char* error = nullptr;
    if (sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &error) != SQLITE_OK) {
      const std::string what = error != nullptr ? error : Message(db);
      sqlite3_free(error);
      throw std::runtime_error(
          fmt::format("run record {}: {} (in: {})", path.string(), what, sql.substr(0, 60)));
    }
  }
  sqlite3_stmt* Prepare(const std::string& sql, const std::filesystem::path& path) const {
    sqlite3_stmt* s = nullptr;
    if (sqlite3_prepare_v3(db, sql.c_str(), -1, SQLITE_PREPARE_PERSISTENT, &s, nullptr) !=
        SQLITE_OK) {
      throw std::runtime_error(fmt::format("run record {}: {}", path.string(), Message(db)));
    }
    return s;
  }
};

RunRecord::RunRecord(std::filesystem::path path, std::unique_ptr<Db> db)
    : path_(std::move(path)), db_(std::move(db)) {}

RunRecord::~RunRecord() {
  if (in_transaction_) {
    try {
      Commit();
    } catch (...) {  // NOLINT(bugprone-empty-catch): a destructor does not throw
    }
  }
}

std::unique_ptr<RunRecord> RunRecord::Create(const std::filesystem::path& path,
                                             const RunInfo& info) {
  if (std::filesystem::exists(path)) {
    throw std::runtime_error(fmt::format(
        "run record {}: exists already (a record is never overwritten)", path.string()));
  }
  auto db = std::make_unique<Db>();
  if (sqlite3_open_v2(path.c_str(), &db->db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr) !=
      SQLITE_OK) {
    throw std::runtime_error(
        fmt::format("run record {}: cannot be created: {}", path.string(), Message(db->db)));
  }
  // WAL: a reader (`sclera record show` during the run) never blocks the writer; synchronous
  // FULL: a committed transaction is on the disk when Commit() returns.
  db->Exec("PRAGMA journal_mode=WAL", path);
  db->Exec("PRAGMA synchronous=FULL", path);
  std::string columns = "t_s REAL NOT NULL";
  for (const std::string& c : SampleColumns()) columns += ", " + c + " REAL";
  db->Exec("CREATE TABLE samples (" + columns + ")", path);
  db->Exec("CREATE TABLE events (t_s REAL NOT NULL, kind TEXT NOT NULL, detail TEXT)", path);
  db->Exec(
      "CREATE TABLE runs (id INTEGER PRIMARY KEY, task TEXT, versions TEXT, calibration TEXT, "
      "started_utc TEXT, ended_utc TEXT, outcome TEXT, reason TEXT)",
      path);
  {
    sqlite3_stmt* s = db->Prepare(
        "INSERT INTO runs (id, task, versions, calibration, started_utc, ended_utc, outcome, "
        "reason) VALUES (1, ?, ?, ?, ?, NULL, 'running', NULL)",
        path);
    const std::string started = info.started_utc.empty() ? NowUtc() : info.started_utc;
    sqlite3_bind_text(s, 1, info.task.c_str(), -1, SQLITE_TRANSIENT);
    sqlite3_bind_text(s, 2, info.versions.c_str(), -1, SQLITE_TRANSIENT);
    sqlite3_bind_text(s, 3, info.calibration.c_str(), -1, SQLITE_TRANSIENT);
    sqlite3_bind_text(s, 4, started.c_str(), -1, SQLITE_TRANSIENT);
    const int rc = sqlite3_step(s);
    sqlite3_finalize(s);
    if (rc != SQLITE_DONE) {
      throw std::runtime_error(fmt::format("run record {}: {}", path.string(), Message(db->db)));
    }
  }
  std::string names = "t_s", marks = "?";
  for (const std::string& c : SampleColumns()) {
    names += ", " + c;
    marks += ", ?";
  }
  db->sample = db->Prepare("INSERT INTO samples (" + names + ") VALUES (" + marks + ")", path);
  db->event = db->Prepare("INSERT INTO events (t_s, kind, detail) VALUES (?, ?, ?)", path);
  return std::unique_ptr<RunRecord>(new RunRecord(path, std::move(db)));
}

void RunRecord::Add(const RecordSample& sample) {
  if (!in_transaction_) {
    db_->Exec("BEGIN", path_);
    in_transaction_ = true;
  }
  sqlite3_stmt* s = db_->sample;
  int k = 1;
  sqlite3_bind_double(s, k++, sample.t);
  for (int i = 0; i < kRecordDofs; ++i) {
    sqlite3_bind_double(s, k++, RecordDofToFile(i, sample.command[static_cast<std::size_t>(i)]));
    sqlite3_bind_double(s, k++, RecordDofToFile(i, sample.measured[static_cast<std::size_t>(i)]));
  }
  for (int a = 0; a < 3; ++a) sqlite3_bind_double(s, k++, sample.p_M_tip[a] * 1e3);
  const int rc = sqlite3_step(s);
  sqlite3_reset(s);
  if (rc != SQLITE_DONE) {
    throw std::runtime_error(fmt::format("run record {}: {}", path_.string(), Message(db_->db)));
  }
}

void RunRecord::Add(const RecordEvent& event) {
  if (!in_transaction_) {
    db_->Exec("BEGIN", path_);
    in_transaction_ = true;
  }
  sqlite3_stmt* s = db_->event;
  sqlite3_bind_double(s, 1, event.t);
  sqlite3_bind_text(s, 2, event.kind.c_str(), -1, SQLITE_TRANSIENT);
  sqlite3_bind_text(s, 3, event.detail.c_str(), -1, SQLITE_TRANSIENT);
  const int rc = sqlite3_step(s);
  sqlite3_reset(s);
  if (rc != SQLITE_DONE) {
    throw std::runtime_error(fmt::format("run record {}: {}", path_.string(), Message(db_->db)));
  }
}

void RunRecord::Commit() {
  if (!in_transaction_) return;
  in_transaction_ = false;
  db_->Exec("COMMIT", path_);
}

void RunRecord::Finish(std::string_view outcome, std::string_view reason) {
  Commit();
  sqlite3_stmt* s =
      db_->Prepare("UPDATE runs SET ended_utc = ?, outcome = ?, reason = ? WHERE id = 1", path_);
  const std::string ended = NowUtc();
  sqlite3_bind_text(s, 1, ended.c_str(), -1, SQLITE_TRANSIENT);
  sqlite3_bind_text(s, 2, outcome.data(), static_cast<int>(outcome.size()), SQLITE_TRANSIENT);
  if (reason.empty()) {
    sqlite3_bind_null(s, 3);
  } else {
    sqlite3_bind_text(s, 3, reason.data(), static_cast<int>(reason.size()), SQLITE_TRANSIENT);
  }
  const int rc = sqlite3_step(s);
  sqlite3_finalize(s);
  if (rc != SQLITE_DONE) {
    throw std::runtime_error(fmt::format("run record {}: {}", path_.string(), Message(db_->db)));
  }
}

// ---------------------------------------------------------------------------------------------
// RunRecorder

struct RunRecorder::Queues {
  explicit Queues(std::size_t capacity) : samples(capacity), events(256) {}
  boost::lockfree::spsc_queue<RecordSample> samples;
  boost::lockfree::spsc_queue<EventSlot> events;
};

RunRecorder::RunRecorder(const std::filesystem::path& path, const RunInfo& info,
                         std::chrono::milliseconds commit_period, std::size_t capacity)
    : record_(RunRecord::Create(path, info)),
      queues_(std::make_unique<Queues>(capacity)),
      period_(commit_period) {
  if (commit_period <= std::chrono::milliseconds(0)) {
    throw std::invalid_argument("RunRecorder: the commit period must be positive");
  }
  writer_ = std::thread([this] { Write(); });
}

RunRecorder::~RunRecorder() {
  if (!finished_) {
    try {
      Finish("aborted", "the recorder was closed before the run ended");
    } catch (...) {  // NOLINT(bugprone-empty-catch): a destructor does not throw
    }
  }
}

bool RunRecorder::Push(const RecordSample& sample) noexcept {
  if (queues_->samples.push(sample)) return true;
  dropped_.fetch_add(1, std::memory_order_relaxed);
  return false;
}

void RunRecorder::PushWaiting(const RecordSample& sample) noexcept {
  while (!queues_->samples.push(sample)) std::this_thread::yield();
}

bool RunRecorder::PushEvent(double t, std::string_view kind, std::string_view detail) noexcept {
  EventSlot e;
  e.t = t;
  CopyCut(kind, e.kind.data(), e.kind.size());
  CopyCut(detail, e.detail.data(), e.detail.size());
  if (queues_->events.push(e)) return true;
  dropped_.fetch_add(1, std::memory_order_relaxed);
  return false;
}

void RunRecorder::Drain() {
  std::int64_t n = 0;
  queues_->samples.consume_all([&](const RecordSample& s) {
    record_->Add(s);
    ++n;
  });
  queues_->events.consume_all([&](const EventSlot& e) {
    record_->Add(RecordEvent{e.t, e.kind.data(), e.detail.data()});
  });
  record_->Commit();
  committed_samples_.fetch_add(n);
}

void RunRecorder::Write() {
  try {
    std::unique_lock<std::mutex> lock(wake_mutex_);
    while (!stop_.load()) {
      wake_.wait_for(lock, period_, [this] { return stop_.load(); });
      Drain();
    }
  } catch (const std::exception& e) {
    error_ = e.what();
  }
}

void RunRecorder::Finish(std::string_view outcome, std::string_view reason) {
  if (finished_) return;
  finished_ = true;
  {
    const std::lock_guard<std::mutex> lock(wake_mutex_);
    stop_ = true;
  }
  wake_.notify_one();
  writer_.join();
  if (!error_.empty()) throw std::runtime_error(error_);
  Drain();  // what arrived after the writer's last pass
  std::string why(reason);
  if (const std::int64_t lost = dropped_.load(); lost > 0) {
    record_->Add(RecordEvent{0.0, "record_overflow",
                             fmt::format("{} samples or events were dropped: the record's queue "
                                         "was full",
                                         lost)});
    if (!why.empty()) why += "; ";
    why += fmt::format("{} record rows dropped", lost);
  }
  record_->Finish(outcome, why);
}

// ---------------------------------------------------------------------------------------------
// Reading

namespace {

// A record opened to read, its statements finalized on leaving.
class Reader {
 public:
  explicit Reader(const std::filesystem::path& path) : path_(path) {
    if (!std::filesystem::is_regular_file(path)) {
      throw std::runtime_error(fmt::format("{}: no such run record", path.string()));
    }
    // Read-write without create: a record left by a killed run has its write-ahead log to
    // recover, which needs the write lock.
    if (sqlite3_open_v2(path.c_str(), &db_, SQLITE_OPEN_READWRITE, nullptr) != SQLITE_OK) {
      throw std::runtime_error(
          fmt::format("{}: cannot be opened: {}", path.string(), Message(db_)));
    }
    sqlite3_busy_timeout(db_, 2000);
    for (const char* table : {"samples", "events", "runs"}) {
      if (Count(fmt::format("SELECT count(*) FROM sqlite_master WHERE type = 'table' AND name = "
                            "'{}'",
                            table)) != 1) {
        throw std::runtime_error(
            fmt::format("{}: not a run record (no table '{}')", path.string(), table));
      }
    }
  }
  ~Reader() { sqlite3_close(db_); }
  Reader(const Reader&) = delete;
  Reader& operator=(const Reader&) = delete;

  sqlite3_stmt* Prepare(const std::string& sql) const {
    sqlite3_stmt* s = nullptr;
    if (sqlite3_prepare_v2(db_, sql.c_str(), -1, &s, nullptr) != SQLITE_OK) {
      throw std::runtime_error(fmt::format("{}: {}", path_.string(), Message(db_)));
    }
    return s;
  }
  std::int64_t Count(const std::string& sql) const {
    sqlite3_stmt* s = Prepare(sql);
    const std::int64_t n = sqlite3_step(s) == SQLITE_ROW ? sqlite3_column_int64(s, 0) : -1;
    sqlite3_finalize(s);
    return n;
  }
  // Calls row(statement) for each row of `sql`.
  template <typename Row>
  void Each(const std::string& sql, const Row& row) const {
    sqlite3_stmt* s = Prepare(sql);
    int rc;
    while ((rc = sqlite3_step(s)) == SQLITE_ROW) row(s);
    sqlite3_finalize(s);
    if (rc != SQLITE_DONE) {
      throw std::runtime_error(fmt::format("{}: {}", path_.string(), Message(db_)));
    }
  }

 private:
  std::filesystem::path path_;
  sqlite3* db_ = nullptr;
};

std::string Text(sqlite3_stmt* s, int column) {
  const unsigned char* t = sqlite3_column_text(s, column);
  return t != nullptr ? reinterpret_cast<const char*>(t) : "";
}

std::string SampleSelect() {
  std::string names = "t_s";
  for (const std::string& c : SampleColumns()) names += ", " + c;
  return "SELECT " + names + " FROM samples ORDER BY t_s";
}

RecordSample SampleRow(sqlite3_stmt* s) {
  RecordSample r;
  int k = 0;
  r.t = sqlite3_column_double(s, k++);
  for (int i = 0; i < kRecordDofs; ++i) {
    r.command[static_cast<std::size_t>(i)] = RecordDofFromFile(i, sqlite3_column_double(s, k++));
    r.measured[static_cast<std::size_t>(i)] = RecordDofFromFile(i, sqlite3_column_double(s, k++));
  }
  for (int a = 0; a < 3; ++a) r.p_M_tip[a] = sqlite3_column_double(s, k++) * 1e-3;
  return r;
}

// A CSV field: quoted when it holds a comma, a quote or a line break.
std::string Csv(const std::string& field) {
  if (field.find_first_of(",\"\n\r") == std::string::npos) return field;
  std::string q = "\"";
  for (const char c : field) {
    if (c == '"') q += '"';
    q += c;
  }
  return q + "\"";
}

}  // namespace

RunRecordSummary ReadRunRecord(const std::filesystem::path& path) {
  const Reader reader(path);
  RunRecordSummary r;
  reader.Each("PRAGMA integrity_check", [&](sqlite3_stmt* s) {
    if (!r.integrity.empty()) r.integrity += "; ";
    r.integrity += Text(s, 0);
  });
  reader.Each(
      "SELECT task, versions, calibration, started_utc, ended_utc, outcome, reason FROM runs "
      "ORDER BY id LIMIT 1",
      [&](sqlite3_stmt* s) {
        r.run = RunInfo{Text(s, 0), Text(s, 1), Text(s, 2), Text(s, 3),
                        Text(s, 4), Text(s, 5), Text(s, 6)};
      });
  bool first = true;
  double previous = 0.0;
  reader.Each(SampleSelect(), [&](sqlite3_stmt* s) {
    const RecordSample x = SampleRow(s);
    if (first) {
      r.first_t = x.t;
      first = false;
    } else {
      r.largest_step = std::max(r.largest_step, x.t - previous);
    }
    previous = x.t;
    r.last_t = x.t;
    ++r.samples;
    for (std::size_t i = 0; i < kRecordDofs; ++i) {
      r.max_tracking_error[i] =
          std::max(r.max_tracking_error[i], std::abs(x.command[i] - x.measured[i]));
    }
  });
  reader.Each("SELECT t_s, kind, detail FROM events ORDER BY t_s, rowid", [&](sqlite3_stmt* s) {
    r.events.push_back({sqlite3_column_double(s, 0), Text(s, 1), Text(s, 2)});
  });
  return r;
}

std::vector<RecordSample> ReadRecordSamples(const std::filesystem::path& path) {
  const Reader reader(path);
  std::vector<RecordSample> out;
  reader.Each(SampleSelect(), [&](sqlite3_stmt* s) { out.push_back(SampleRow(s)); });
  return out;
}

std::int64_t ExportRunRecord(const std::filesystem::path& path, const std::filesystem::path& dir) {
  const Reader reader(path);
  std::filesystem::create_directories(dir);
  const auto open = [&](const char* name) {
    std::ofstream f(dir / name);
    if (!f) throw std::runtime_error(fmt::format("{}: cannot be written", (dir / name).string()));
    return f;
  };
  std::int64_t n = 0;
  {
    std::ofstream f = open("samples.csv");
    f << "t_s";
    for (const std::string& c : SampleColumns()) f << ',' << c;
    f << '\n';
    const int columns = 1 + static_cast<int>(SampleColumns().size());
    reader.Each(SampleSelect(), [&](sqlite3_stmt* s) {
      for (int k = 0; k < columns; ++k) {
        if (k > 0) f << ',';
        f << fmt::format("{:.9g}", sqlite3_column_double(s, k));
      }
      f << '\n';
      ++n;
    });
  }
  {
    std::ofstream f = open("events.csv");
    f << "t_s,kind,detail\n";
    reader.Each("SELECT t_s, kind, detail FROM events ORDER BY t_s, rowid", [&](sqlite3_stmt* s) {
      f << fmt::format("{:.6f}", sqlite3_column_double(s, 0)) << ',' << Csv(Text(s, 1)) << ','
        << Csv(Text(s, 2)) << '\n';
    });
  }
  {
    std::ofstream f = open("run.csv");
    f << "field,value\n";
    reader.Each(
        "SELECT task, versions, calibration, started_utc, ended_utc, outcome, reason FROM runs",
        [&](sqlite3_stmt* s) {
          const char* names[] = {"task",      "versions", "calibration", "started_utc",
                                 "ended_utc", "outcome",  "reason"};
          for (int k = 0; k < 7; ++k) f << names[k] << ',' << Csv(Text(s, k)) << '\n';
        });
  }
  return n;
}

}  // namespace sclera
