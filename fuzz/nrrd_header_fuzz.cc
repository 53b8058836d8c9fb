// libFuzzer target for the NRRD reader. Every input goes to the header parser, to the volume
// and height-map readers from memory (raw and gzip data paths) and, written to a file in a
// sandbox folder holding small data files "a.raw" and "a.raw.gz", to the file readers (attached
// and detached headers). Each must return or throw VolumeFileError; anything else escaping
// (another exception, a crash, a sanitizer report, a hang, a leak, an allocation over the
// fuzzer's limit) is a finding. Built and run by scripts/fuzz.sh; not part of the CMake build.

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <string_view>

#include <zlib.h>

#include "geometry/oct/nrrd.h"

namespace {

namespace fs = std::filesystem;

void WriteFile(const fs::path& path, std::string_view bytes) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) __builtin_trap();
  std::fwrite(bytes.data(), 1, bytes.size(), f);
  std::fclose(f);
}

fs::path g_sandbox;  // removed at exit

// A folder with data files a detached header may name ("a.raw": 64 bytes; "a.raw.gz": the
// same bytes gzipped).
const fs::path& Sandbox() {
  static const fs::path dir = [] {
    // tmpfs when there is one: rewriting a file on a disk costs milliseconds per input.
    std::error_code ec;
    const fs::path base =
        fs::is_directory("/dev/shm", ec) ? fs::path("/dev/shm") : fs::temp_directory_path();
    const fs::path d = base / ("sclera_nrrd_fuzz_" + std::to_string(::getpid()));
    fs::create_directories(d);
    g_sandbox = d;
    std::atexit([] {
      std::error_code e;
      fs::remove_all(g_sandbox, e);
    });
    std::string raw(64, '\0');
    for (int i = 0; i < 64; ++i) raw[i] = static_cast<char>(i * 37);
    WriteFile(d / "a.raw", raw);
    uLongf size = compressBound(64) + 32;
    std::string gz(size, '\0');
    z_stream zs{};
    deflateInit2(&zs, 6, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY);
    zs.next_in = reinterpret_cast<Bytef*>(raw.data());
    zs.avail_in = 64;
    zs.next_out = reinterpret_cast<Bytef*>(gz.data());
    zs.avail_out = static_cast<uInt>(gz.size());
    deflate(&zs, Z_FINISH);
    gz.resize(zs.total_out);
    deflateEnd(&zs);
    WriteFile(d / "a.raw.gz", gz);
    return d;
  }();
  return dir;
}

template <typename Read>
void Try(Read read) {
  try {
    read();
  } catch (const sclera::VolumeFileError&) {
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  const std::string label = "fuzz.nrrd";
  bool sandboxed = true;  // no data file, or a plain name inside the sandbox
  Try([&] {
    const sclera::NrrdHeader h = sclera::ParseNrrdHeader(bytes, label);
    // Invariants of a header the parser accepted.
    if (h.data_offset > size || h.data_bytes() > sclera::kMaxNrrdDataBytes ||
        h.directions.size() != static_cast<std::size_t>(h.dimension) ||
        h.sizes.size() != static_cast<std::size_t>(h.dimension)) {
      __builtin_trap();
    }
    sandboxed =
        h.data_file.find('/') == std::string::npos && h.data_file != "." && h.data_file != "..";
  });
  Try([&] {
    const sclera::Volume v = sclera::ReadNrrdFromMemory(bytes, label);
    if (v.byte_count() == 0) __builtin_trap();
  });
  Try([&] {
    const sclera::HeightMap m = sclera::ReadHeightMapNrrdFromMemory(bytes, label);
    if (m.values.size() != static_cast<std::size_t>(m.sizes[0] * m.sizes[1])) __builtin_trap();
  });
  if (sandboxed) {
    const fs::path file = Sandbox() / "input.nhdr";
    WriteFile(file, bytes);
    Try([&] { (void)sclera::ReadNrrd(file); });
    Try([&] { (void)sclera::ReadHeightMapNrrd(file); });
  }
  return 0;
}
