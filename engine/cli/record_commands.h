#pragma once

#include <ostream>
#include <string>

namespace sclera::cli {

/// `sclera record show RUN.sqlite [--json]` options.
struct RecordShowOptions {
  std::string record;
  bool json = false;
};

/// `sclera record export RUN.sqlite --csv DIR` options.
struct RecordExportOptions {
  std::string record;
  std::string csv_dir;
  bool json = false;
};

/// The run's task, outcome and reason, its samples (count, span, largest gap, the largest
/// command−measurement difference per DOF), its events and the database's integrity check.
/// Exit 0 when the record is sound, 1 when its integrity check fails.
/// @throws UsageError when the file is missing or not a run record.
int RunRecordShow(const RecordShowOptions& options, std::ostream& out);

/// DIR/samples.csv, DIR/events.csv and DIR/run.csv (units in the column names). Exit 0.
/// @throws UsageError when the file is missing or not a run record.
int RunRecordExport(const RecordExportOptions& options, std::ostream& out);

}  // namespace sclera::cli
