#pragma once

#include <bit>
#include <cstdint>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "geometry/oct/height_map.h"
#include "geometry/oct/volume.h"

namespace sclera {

/// A volume or image file that cannot be read (or written) as asked. what() is
/// "<file>: <where>: <problem>", e.g. `eye.nrrd: field 'sizes': expected 3 positive integers,
/// got "512 0 12"` or `eye.nrrd: data: file ends after 1000 of 2048 bytes`.
class VolumeFileError : public std::runtime_error {
 public:
  /// `where` names the part of the file: "field 'sizes'", "data", "header line 4", "page 3".
  VolumeFileError(std::string file, std::string where, const std::string& problem)
      : std::runtime_error(file + ": " + where + ": " + problem),
        file_(std::move(file)),
        where_(std::move(where)) {}
  /// The file as named by the caller (or the data file a header points to).
  [[nodiscard]] const std::string& file() const { return file_; }
  /// The field or part of the file the problem is in.
  [[nodiscard]] const std::string& where() const { return where_; }

 private:
  std::string file_;
  std::string where_;
};

/// How NRRD sample data is stored after the header.
enum class NrrdEncoding {
  kRaw,   ///< the samples' bytes as they are
  kGzip,  ///< a gzip stream of them (NRRD "gzip" or "gz")
};

/// Sample types a NRRD file may hold that sclera reads. kFloat64 is converted to float on
/// reading (OCT intensities need no more than float's 24-bit mantissa).
enum class NrrdType { kUInt8, kUInt16, kFloat32, kFloat64 };

/// Bytes per sample of a NRRD type.
[[nodiscard]] int NrrdTypeSize(NrrdType type);

/// A parsed and validated NRRD header (format: teem.sourceforge.net/nrrd/format.html). All
/// geometry is in SI and in the OCT frame M: the file's mm become m, and a file in
/// right-anterior-superior or left-anterior-superior space is turned into
/// left-posterior-superior coordinates as ITK does (M's axes are LPS's axes; spaces without an
/// anatomical meaning — scanner-xyz, 3D-right/left-handed, `space dimension: 3` — are taken as
/// they are).
struct NrrdHeader {
  int version = 0;  ///< n of the magic "NRRD000n", 1…5
  NrrdType type = NrrdType::kUInt8;
  int dimension = 0;                ///< 3 for a volume, 2 for a height map
  std::vector<std::int64_t> sizes;  ///< samples per axis, axis 0 fastest
  NrrdEncoding encoding = NrrdEncoding::kRaw;
  std::endian endian = std::endian::little;  ///< byte order of multi-byte samples
  /// The step along each axis in M [m], from `space directions` or, without them, from
  /// `spacings` along M's axes x, y, z in order.
  std::vector<Eigen::Vector3d> directions;
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();  ///< centre of sample 0 in M [m]
  std::vector<std::string> kinds;                    ///< `kinds`, empty when absent
  std::int64_t line_skip = 0;  ///< lines skipped before the data (before decompression)
  /// Bytes skipped after the line skip (after decompression for gzip); -1 (raw only): the
  /// data are the file's last bytes.
  std::int64_t byte_skip = 0;
  /// `data file` as written (relative to the header's folder unless absolute); empty when
  /// the data follow the header.
  std::string data_file;
  std::string sample_units;  ///< `sample units`, empty when absent
  /// Offset in the parsed text of the first byte after the blank line that ends the header
  /// (the text's size when it has no blank line).
  std::size_t data_offset = 0;

  /// Product of the sizes.
  [[nodiscard]] std::int64_t sample_count() const;
  /// Bytes of sample data the header declares (sample_count() × the type's size).
  [[nodiscard]] std::uint64_t data_bytes() const;
};

/// Largest sample data the reader accepts [bytes] (16 GiB); larger headers are rejected
/// before anything is allocated.
inline constexpr std::uint64_t kMaxNrrdDataBytes = std::uint64_t{16} << 30;

/// Parses and validates a NRRD header from `text`, which may go on past the header (the
/// header ends at the first empty line, or at the end of the text). Geometry in M, in m.
/// Supports magics NRRD0001–NRRD0005; types uint8, uint16, float (all NRRD spellings) and
/// double; dimension 2 or 3; encodings raw and gzip; `data file` with a single file name.
/// A volume (or height map) needs `space directions` (with `space` or `space dimension: 3`)
/// or `spacings`; a missing `space origin` means (0, 0, 0), as in ITK.
/// @throws VolumeFileError naming `file_label` and the field, for a missing, malformed,
///         unsupported or inconsistent field.
[[nodiscard]] NrrdHeader ParseNrrdHeader(std::string_view text, const std::string& file_label);

/// Reads a 3-D NRRD volume (attached `.nrrd` or detached `.nhdr` header; raw or gzip data;
/// little or big endian). Axes come in the file's order (NRRD's axis 0 is Volume's axis 0).
/// Frames: M (LPS for anatomical spaces); units: m.
/// @throws VolumeFileError for a bad header, a missing or short data file, a corrupt gzip
///         stream, or data longer than the header declares.
[[nodiscard]] Volume ReadNrrd(const std::filesystem::path& file);

/// The same for an attached-header NRRD held in memory (`bytes` is the whole file);
/// `file_label` names it in messages. A `data file` field is relative to the current folder.
/// @throws VolumeFileError as ReadNrrd.
[[nodiscard]] Volume ReadNrrdFromMemory(std::string_view bytes, const std::string& file_label);

/// How WriteNrrd stores a file.
struct NrrdWriteOptions {
  NrrdEncoding encoding = NrrdEncoding::kGzip;
  int gzip_level = 1;     ///< zlib level, 0 (stored) … 9 (smallest); 1 is fastest
  bool detached = false;  ///< header at the path, data beside it in "<stem>.raw[.gz]"
};

/// Writes `volume` as NRRD0004 that 3D Slicer and ITK open with its geometry: `space:
/// left-posterior-superior`, `space directions` and `space origin` in mm, `kinds: domain
/// domain domain`, `endian: little`. Each file is written to a temporary name and renamed, so a
/// crash never leaves a half-written file (a detached header is renamed after its data).
/// @throws std::invalid_argument for an empty volume or a gzip level outside 0…9.
/// @throws VolumeFileError when a file cannot be written.
void WriteNrrd(const Volume& volume, const std::filesystem::path& file,
               const NrrdWriteOptions& options = {});

/// Writes a height map as a 2-D float NRRD: `space dimension: 3`, two space directions
/// (3-vectors) and the space origin in mm, values in mm (`sample units: mm`), NaN kept.
/// @throws std::invalid_argument for empty sizes, a values count that is not their product,
///         or non-finite or parallel directions.
/// @throws VolumeFileError when a file cannot be written.
void WriteHeightMapNrrd(const HeightMap& map, const std::filesystem::path& file,
                        const NrrdWriteOptions& options = {});

/// Reads a 2-D NRRD height map (float or double samples in mm, `sample units: mm` required)
/// into metres; NaN kept. Geometry in M [m].
/// @throws VolumeFileError as ReadNrrd, and for a dimension other than 2 or other sample units.
[[nodiscard]] HeightMap ReadHeightMapNrrd(const std::filesystem::path& file);

/// The same from an attached-header NRRD held in memory.
/// @throws VolumeFileError as ReadHeightMapNrrd.
[[nodiscard]] HeightMap ReadHeightMapNrrdFromMemory(std::string_view bytes,
                                                    const std::string& file_label);

}  // namespace sclera
