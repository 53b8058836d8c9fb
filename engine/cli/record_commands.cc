#include "engine/cli/record_commands.h"

#include <stdexcept>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "engine/cli/parse.h"
#include "engine/execution/run_record.h"

namespace sclera::cli {
namespace {

using Json = nlohmann::ordered_json;

// A record read, its failures as usage errors (the file given is wrong, not the program).
template <typename Read>
auto Reading(const std::string& file, const Read& read) {
  if (file.empty()) throw UsageError("record: a RUN.sqlite file is needed");
  try {
    return read();
  } catch (const std::runtime_error& e) {
    throw UsageError(e.what());
  }
}

}  // namespace

int RunRecordShow(const RecordShowOptions& o, std::ostream& out) {
  const RunRecordSummary r = Reading(o.record, [&] { return ReadRunRecord(o.record); });
  const bool sound = r.integrity == "ok";
  if (o.json) {
    Json tracking = Json::object();
    for (int i = 0; i < kRecordDofs; ++i) {
      tracking[fmt::format("{}_{}", RecordDofName(i), RecordDofUnit(i))] =
          RecordDofToFile(i, r.max_tracking_error[static_cast<std::size_t>(i)]);
    }
    Json events = Json::array();
    for (const RecordEvent& e : r.events) {
      events.push_back({{"t_s", e.t}, {"kind", e.kind}, {"detail", e.detail}});
    }
    const Json j = {{"record", o.record},
                    {"integrity", r.integrity},
                    {"task", r.run.task},
                    {"versions", r.run.versions},
                    {"calibration", r.run.calibration},
                    {"started_utc", r.run.started_utc},
                    {"ended_utc", r.run.ended_utc},
                    {"outcome", r.run.outcome},
                    {"reason", r.run.reason},
                    {"samples", r.samples},
                    {"first_t_s", r.first_t},
                    {"last_t_s", r.last_t},
                    {"largest_step_ms", r.largest_step * 1e3},
                    {"max_tracking_error", tracking},
                    {"events", events}};
    out << j.dump() << "\n";
  } else {
    out << fmt::format(
        "{}: {}{}; task {}; {} samples over {:.3f} s (largest step {:.3f} ms); "
        "{} events; integrity {}\n",
        o.record, r.run.outcome, r.run.reason.empty() ? "" : " (" + r.run.reason + ")",
        r.run.task.empty() ? "-" : r.run.task, r.samples, r.last_t - r.first_t,
        r.largest_step * 1e3, r.events.size(), r.integrity);
    for (const RecordEvent& e : r.events) {
      out << fmt::format("  {:10.3f} s  {}  {}\n", e.t, e.kind, e.detail);
    }
  }
  return sound ? 0 : 1;
}

int RunRecordExport(const RecordExportOptions& o, std::ostream& out) {
  if (o.csv_dir.empty()) throw UsageError("record export: --csv DIR is needed");
  const std::int64_t n = Reading(o.record, [&] { return ExportRunRecord(o.record, o.csv_dir); });
  if (o.json) {
    out << Json{{"record", o.record}, {"csv", o.csv_dir}, {"samples", n}}.dump() << "\n";
  } else {
    out << fmt::format("{}: {} samples written to {}/samples.csv, events.csv, run.csv\n", o.record,
                       n, o.csv_dir);
  }
  return 0;
}

}  // namespace sclera::cli
