// Every input of the fuzzer's seed corpus and every input that ever crashed or hung the NRRD
// reader goes through the header parser and the full readers (from memory and from a file):
// each must read or throw VolumeFileError, never crash, hang or throw anything else.
// Names say what is expected: "valid_*" reads (as a volume or a height map), "invalid_*" is
// rejected; other names (crash regressions, header-only seeds) may do either.

#include <algorithm>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "geometry/oct/nrrd.h"
#include "tests/support/test_data.h"

namespace sclera {
namespace {

namespace fs = std::filesystem;

fs::path TestDataDir() { return SCLERA_TEST_DATA_DIR; }

std::string ReadAll(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

std::vector<fs::path> FilesIn(const fs::path& dir) {
  std::vector<fs::path> files;
  if (!fs::is_directory(dir)) return files;
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string name = e.path().filename().string();
    if (e.is_regular_file() && name.front() != '.' && name != "README.md") {
      files.push_back(e.path());
    }
  }
  std::sort(files.begin(), files.end());
  return files;
}

// Outcome of one reader on one input: true when it read, false for a VolumeFileError; any
// other exception fails the test (a crash fails the whole program).
template <typename Read>
bool Reads(const std::string& what, const fs::path& input, Read read) {
  try {
    read();
    return true;
  } catch (const VolumeFileError&) {
    return false;
  } catch (const std::exception& e) {
    ADD_FAILURE() << input.filename() << ": " << what
                  << " threw a non-VolumeFileError: " << e.what();
  } catch (...) {
    ADD_FAILURE() << input.filename() << ": " << what << " threw a non-exception";
  }
  return false;
}

void FeedEveryFile(const fs::path& dir, bool check_names) {
  const std::vector<fs::path> files = FilesIn(dir);
  if (check_names) {
    ASSERT_FALSE(files.empty()) << dir;
  }
  const fs::path temp = test::TempDir("nrrd_corpus");
  for (const fs::path& input : files) {
    SCOPED_TRACE(input.filename().string());
    const std::string bytes = ReadAll(input);
    const std::string label = input.filename().string();
    bool detached = false;
    const bool parses = Reads("ParseNrrdHeader", input,
                              [&] { detached = !ParseNrrdHeader(bytes, label).data_file.empty(); });
    const bool volume =
        Reads("ReadNrrdFromMemory", input, [&] { (void)ReadNrrdFromMemory(bytes, label); });
    const bool map = Reads("ReadHeightMapNrrdFromMemory", input,
                           [&] { (void)ReadHeightMapNrrdFromMemory(bytes, label); });
    // From a file: as .nrrd, and as a detached-looking .nhdr in a folder of its own.
    const fs::path as_file = temp / ("input" + input.extension().string());
    {
      std::ofstream out(as_file, std::ios::binary);
      out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    }
    const bool volume_file = Reads("ReadNrrd", input, [&] { (void)ReadNrrd(as_file); });
    const bool map_file =
        Reads("ReadHeightMapNrrd", input, [&] { (void)ReadHeightMapNrrd(as_file); });
    fs::remove(as_file);

    if (!detached) {  // memory readers refuse data files; file readers look for them
      EXPECT_EQ(volume, volume_file) << "memory and file readers disagree";
      EXPECT_EQ(map, map_file) << "memory and file readers disagree";
    }
    if (volume || map) {
      EXPECT_TRUE(parses) << "read without a valid header";
    }
    if (check_names && label.starts_with("valid_")) {
      EXPECT_TRUE(volume || map) << "should read";
    }
    if (check_names && label.starts_with("invalid_")) {
      EXPECT_FALSE(volume || map) << "should fail";
    }
  }
}

TEST(NrrdCorpus, SeedsReadOrFailCleanly) { FeedEveryFile(TestDataDir() / "nrrd_corpus", true); }

TEST(NrrdCorpus, PastCrashesReadOrFailCleanly) {
  FeedEveryFile(TestDataDir() / "nrrd_crashes", false);
}

}  // namespace
}  // namespace sclera
