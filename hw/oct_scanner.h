#pragma once

#include <cstdint>
#include <string_view>

#include <Eigen/Core>

#include "geometry/oct/volume.h"

namespace sclera {

/// When a scan was acquired: the first and last A-scan, on the engine's monotonic clock
/// (CLOCK_MONOTONIC) [s] — the clock the control cycle runs on, so that a scan can be put beside
/// the joint positions of the same instant. A backend converts the scanner's own timestamps
/// (e.g. its line-trigger counter) to this clock.
struct ScanTime {
  double start = 0.0;
  double end = 0.0;
};

/// One B-scan: a single slice, stored as a Volume whose size along the slow lateral axis is 1.
/// Posed in the OCT frame M; depth is optical path length (image space), not yet corrected for
/// the media's group indices or refraction.
struct BScan {
  /// Increases by one per B-scan the scanner delivered since Start(); a gap means B-scans were
  /// dropped.
  std::int64_t sequence = -1;
  /// The volume this B-scan belongs to (its VolumeScan::sequence), −1 in a B-scan-only pattern.
  std::int64_t volume_sequence = -1;
  int index_in_volume = 0;  ///< position along the slow axis within its volume
  ScanTime time;
  Volume image;
};

/// A complete volume: all its B-scans, in M, depth as optical path length.
struct VolumeScan {
  std::int64_t sequence = -1;  ///< increases by one per complete volume since Start()
  ScanTime time;
  Volume volume;
};

/// What to acquire: a raster over a field of view in M, repeated until Stop().
struct ScanPattern {
  int a_scans_per_b_scan = 512;   ///< fast axis
  int b_scans_per_volume = 128;   ///< slow axis; 1 for B-scans only
  int samples_per_a_scan = 1024;  ///< depth samples
  Eigen::Vector3d field_of_view = Eigen::Vector3d(10e-3, 10e-3, 3.5e-3);  ///< fast, slow, depth [m]
  double a_scan_rate = 76e3;                                              ///< [Hz]
};

enum class ScanStatus : std::uint8_t {
  kNew,         ///< a newer scan than the caller's was copied out
  kNoNewData,   ///< nothing newer yet; the caller's scan is untouched
  kNotRunning,  ///< the scanner is not acquiring
  kError,       ///< the device reported an error; see the backend's log
};

/// "new", "no new data", "not running", "error".
[[nodiscard]] std::string_view ToString(ScanStatus status);

/// A surgical OCT scanner (Telesto class) delivering timestamped B-scans and volumes. The
/// supervisor polls it from its own thread; the calls never block on the device.
///
/// Latest*() hand out the newest complete scan only (supervision wants the freshest image, not
/// a backlog) and copy it into the caller's buffer, which is reused without allocation once it
/// has the pattern's size. No backend exists yet; a simulated scanner will render the anatomy
/// model with the tool at the simulated robot's pose.
class OctScanner {
 public:
  virtual ~OctScanner() = default;

  /// Starts acquiring `pattern`. Returns kError when the device refuses it.
  [[nodiscard]] virtual ScanStatus Start(const ScanPattern& pattern) = 0;
  /// Stops acquiring; scans already delivered stay valid.
  virtual void Stop() = 0;

  /// Copies the newest B-scan into `*scan` when it is newer than `scan->sequence`.
  [[nodiscard]] virtual ScanStatus LatestBScan(BScan* scan) = 0;
  /// Copies the newest complete volume into `*volume` when newer than `volume->sequence`.
  [[nodiscard]] virtual ScanStatus LatestVolume(VolumeScan* volume) = 0;
};

}  // namespace sclera
