#include "geometry/oct/nrrd.h"

#include <zlib.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <random>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "tests/support/test_data.h"

namespace sclera {
namespace {

using ::testing::ContainsRegex;
using ::testing::Eq;
using ::testing::HasSubstr;
using ::testing::StartsWith;

namespace fs = std::filesystem;

std::string ReadAll(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

void WriteAll(const fs::path& path, std::string_view bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

// gzip (RFC 1952) of `data` by zlib, independently of the code under test.
std::string Gzip(std::string_view data, int level = 6) {
  z_stream zs{};
  EXPECT_EQ(deflateInit2(&zs, level, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY), Z_OK);
  std::string out(deflateBound(&zs, static_cast<uLong>(data.size())) + 64, '\0');
  zs.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(data.data()));
  zs.avail_in = static_cast<uInt>(data.size());
  zs.next_out = reinterpret_cast<Bytef*>(out.data());
  zs.avail_out = static_cast<uInt>(out.size());
  EXPECT_EQ(deflate(&zs, Z_FINISH), Z_STREAM_END);
  out.resize(zs.total_out);
  deflateEnd(&zs);
  return out;
}

std::string Gunzip(std::string_view data) {
  z_stream zs{};
  EXPECT_EQ(inflateInit2(&zs, 15 + 16), Z_OK);
  std::string out;
  std::string buf(1 << 16, '\0');
  zs.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(data.data()));
  zs.avail_in = static_cast<uInt>(data.size());
  int ret = Z_OK;
  while (ret != Z_STREAM_END) {
    zs.next_out = reinterpret_cast<Bytef*>(buf.data());
    zs.avail_out = static_cast<uInt>(buf.size());
    ret = inflate(&zs, Z_NO_FLUSH);
    if (ret != Z_OK && ret != Z_STREAM_END) {
      ADD_FAILURE() << "test gunzip failed: " << ret;
      break;
    }
    out.append(buf.data(), buf.size() - zs.avail_out);
  }
  inflateEnd(&zs);
  return out;
}

std::string RandomBytes(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::string s(n, '\0');
  for (char& c : s) c = static_cast<char>(rng() & 0xff);
  return s;
}

// A volume whose every byte is random: for float voxels that includes NaNs with payloads,
// infinities and denormals, which a bit-exact round trip must keep.
Volume RandomVolume(VoxelType type, const Volume::Sizes& sizes, const Eigen::Vector3d& origin,
                    const Eigen::Matrix3d& directions, unsigned seed) {
  Volume v(type, sizes, origin, directions);
  const std::string bytes = RandomBytes(v.byte_count(), seed);
  std::memcpy(v.mutable_bytes(), bytes.data(), bytes.size());
  return v;
}

// Depth-fastest grid as scanners write it: axis 0 is the A-scan (≈ +z_M), anisotropic
// spacing, rotated off M's axes by 0.25 rad.
Eigen::Matrix3d DepthFastestDirections() {
  Eigen::Matrix3d steps;
  steps.col(0) = Eigen::Vector3d(0, 0, 3.1e-6);   // depth, 3.1 µm
  steps.col(1) = Eigen::Vector3d(12.7e-6, 0, 0);  // fast lateral
  steps.col(2) = Eigen::Vector3d(0, 47.3e-6, 0);  // slow lateral
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.25, Eigen::Vector3d(1, 2, 3).normalized()).matrix();
  return R * steps;
}

void ExpectSameVoxels(const Volume& a, const Volume& b) {
  ASSERT_EQ(a.type(), b.type());
  ASSERT_EQ(a.sizes(), b.sizes());
  EXPECT_EQ(std::memcmp(a.bytes(), b.bytes(), a.byte_count()), 0) << "voxel data differ";
}

void ExpectNear(const Eigen::MatrixXd& actual, const Eigen::MatrixXd& expected, double rel) {
  for (Eigen::Index c = 0; c < expected.cols(); ++c) {
    const double scale = std::max(expected.col(c).norm(), 1e-300);
    EXPECT_LE((actual.col(c) - expected.col(c)).norm(), rel * scale)
        << "column " << c << ": " << actual.col(c).transpose() << " vs "
        << expected.col(c).transpose();
  }
}

std::set<std::string> FilesIn(const fs::path& dir) {
  std::set<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.insert(e.path().filename().string());
  return names;
}

// A hand-written header: fields in order, each replaceable or removable.
class Header {
 public:
  Header() = default;
  Header& Set(const std::string& name, const std::string& value) {
    for (auto& f : fields_) {
      if (f.first == name) {
        f.second = value;
        return *this;
      }
    }
    fields_.emplace_back(name, value);
    return *this;
  }
  Header& Drop(const std::string& name) {
    std::erase_if(fields_, [&](const auto& f) { return f.first == name; });
    return *this;
  }
  Header& Magic(const std::string& magic) {
    magic_ = magic;
    return *this;
  }
  // The header text, ended by its blank line.
  [[nodiscard]] std::string Text() const {
    std::string s = magic_ + "\n";
    for (const auto& [name, value] : fields_) s += name + ": " + value + "\n";
    return s + "\n";
  }

 private:
  std::string magic_ = "NRRD0004";
  // A 4 × 4 × 2 uint8 volume, 32 bytes of data.
  std::vector<std::pair<std::string, std::string>> fields_ = {
      {"type", "uint8"},
      {"dimension", "3"},
      {"space", "left-posterior-superior"},
      {"sizes", "4 4 2"},
      {"space directions", "(0.01,0,0) (0,0.01,0) (0,0,0.003)"},
      {"kinds", "domain domain domain"},
      {"endian", "little"},
      {"encoding", "raw"},
      {"space origin", "(0,0,0)"},
  };
};

// The message of the VolumeFileError reading `bytes` throws ("" when it reads); any other
// exception fails the test.
std::string ErrorOf(const std::string& bytes, const std::string& label = "eye.nrrd") {
  try {
    (void)ReadNrrdFromMemory(bytes, label);
  } catch (const VolumeFileError& e) {
    return e.what();
  }
  return "";
}

std::string FileErrorOf(const fs::path& path) {
  try {
    (void)ReadNrrd(path);
  } catch (const VolumeFileError& e) {
    return e.what();
  }
  return "";
}

const std::string k32 = RandomBytes(32, 7);

// ---------------------------------------------------------------- round trips

class NrrdRoundTrip : public ::testing::TestWithParam<std::tuple<VoxelType, NrrdEncoding, bool>> {};

TEST_P(NrrdRoundTrip, KeepsVoxelsBitExactAndGeometry) {
  const auto [type, encoding, detached] = GetParam();
  const fs::path dir = test::TempDir("nrrd_round_trip");
  const Eigen::Matrix3d D = DepthFastestDirections();
  const Eigen::Vector3d origin(-1.234e-3, 2.5e-3, 0.7e-3);
  const Volume v = RandomVolume(type, {37, 11, 5}, origin, D, 17 + static_cast<unsigned>(type));
  const fs::path file = dir / (detached ? "eye.nhdr" : "eye.nrrd");
  NrrdWriteOptions options;
  options.encoding = encoding;
  options.detached = detached;
  WriteNrrd(v, file, options);

  const Volume r = ReadNrrd(file);
  ExpectSameVoxels(r, v);
  ExpectNear(r.directions(), D, 1e-12);
  ExpectNear(r.origin(), origin, 1e-12);
  EXPECT_EQ(r.depth_axis(), 0) << "the A-scan axis keeps its place and direction";

  // Only the files asked for, no temporary left over.
  const std::string data_name = encoding == NrrdEncoding::kGzip ? "eye.raw.gz" : "eye.raw";
  const std::set<std::string> expected =
      detached ? std::set<std::string>{"eye.nhdr", data_name} : std::set<std::string>{"eye.nrrd"};
  EXPECT_EQ(FilesIn(dir), expected);
}

INSTANTIATE_TEST_SUITE_P(AllTypesEncodingsLayouts, NrrdRoundTrip,
                         ::testing::Combine(::testing::Values(VoxelType::kUInt8, VoxelType::kUInt16,
                                                              VoxelType::kFloat32),
                                            ::testing::Values(NrrdEncoding::kRaw,
                                                              NrrdEncoding::kGzip),
                                            ::testing::Bool()));

TEST(NrrdWriter, HeaderStatesGeometryInMillimetresForSlicer) {
  const fs::path dir = test::TempDir("nrrd_header_text");
  Eigen::Matrix3d D;
  D << 0, 2e-5, 0,  //
      0, 0, 5e-5,   //
      3e-6, 0, 0;
  const Volume v =
      RandomVolume(VoxelType::kUInt16, {8, 4, 2}, Eigen::Vector3d(1e-3, -2e-3, 4e-3), D, 3);
  WriteNrrd(v, dir / "eye.nrrd");
  const std::string bytes = ReadAll(dir / "eye.nrrd");
  const std::size_t end = bytes.find("\n\n");
  ASSERT_NE(end, std::string::npos);
  const std::string header = bytes.substr(0, end + 1);
  EXPECT_THAT(header, StartsWith("NRRD0004\n"));
  EXPECT_THAT(header, HasSubstr("\ntype: uint16\n"));
  EXPECT_THAT(header, HasSubstr("\ndimension: 3\n"));
  EXPECT_THAT(header, HasSubstr("\nspace: left-posterior-superior\n"));
  EXPECT_THAT(header, HasSubstr("\nsizes: 8 4 2\n"));
  EXPECT_THAT(header, HasSubstr("\nkinds: domain domain domain\n"));
  EXPECT_THAT(header, HasSubstr("\nendian: little\n"));
  EXPECT_THAT(header, HasSubstr("\nencoding: gzip\n"));

  // The numbers, parsed here independently, are the steps and origin in mm.
  const std::regex vec(R"(\(([^,]+),([^,]+),([^)]+)\))");
  auto vectors_of = [&](const std::string& field) {
    const std::size_t at = header.find("\n" + field + ": ");
    EXPECT_NE(at, std::string::npos) << field;
    const std::string line =
        header.substr(at + field.size() + 3, header.find('\n', at + 1) - at - field.size() - 3);
    std::vector<Eigen::Vector3d> out;
    for (auto it = std::sregex_iterator(line.begin(), line.end(), vec);
         it != std::sregex_iterator(); ++it) {
      out.emplace_back(std::stod((*it)[1]), std::stod((*it)[2]), std::stod((*it)[3]));
    }
    return out;
  };
  const auto dirs = vectors_of("space directions");
  ASSERT_EQ(dirs.size(), 3u);
  ExpectNear(dirs[0], Eigen::Vector3d(0, 0, 0.003), 1e-12);
  ExpectNear(dirs[1], Eigen::Vector3d(0.02, 0, 0), 1e-12);
  ExpectNear(dirs[2], Eigen::Vector3d(0, 0.05, 0), 1e-12);
  const auto origin = vectors_of("space origin");
  ASSERT_EQ(origin.size(), 1u);
  ExpectNear(origin[0], Eigen::Vector3d(1, -2, 4), 1e-12);

  // The data are a standard gzip stream of the little-endian voxels.
  const std::string data = Gunzip(std::string_view(bytes).substr(end + 2));
  ASSERT_EQ(data.size(), v.byte_count());
  EXPECT_EQ(std::memcmp(data.data(), v.bytes(), data.size()), 0);
}

TEST(NrrdWriter, GzipLevelTradesSizeForSpeed) {
  const fs::path dir = test::TempDir("nrrd_levels");
  Volume v(VoxelType::kUInt8, {64, 64, 16}, Eigen::Vector3d::Zero(), Eigen::Matrix3d::Identity());
  for (std::int64_t i = 0; i < v.voxel_count(); ++i) v.SetValue(i, (i / 64) % 7 * 30);
  NrrdWriteOptions stored;
  stored.gzip_level = 0;
  NrrdWriteOptions best;
  best.gzip_level = 9;
  WriteNrrd(v, dir / "stored.nrrd", stored);
  WriteNrrd(v, dir / "best.nrrd", best);
  EXPECT_GT(fs::file_size(dir / "stored.nrrd"), v.byte_count());
  EXPECT_LT(fs::file_size(dir / "best.nrrd"), v.byte_count() / 10);
  ExpectSameVoxels(ReadNrrd(dir / "stored.nrrd"), v);
  ExpectSameVoxels(ReadNrrd(dir / "best.nrrd"), v);
}

TEST(NrrdWriter, RejectsBadArgumentsAndUnwritableFolders) {
  const fs::path dir = test::TempDir("nrrd_writer_errors");
  const Volume v(VoxelType::kUInt8, {2, 2, 2}, Eigen::Vector3d::Zero(),
                 Eigen::Matrix3d::Identity());
  NrrdWriteOptions bad;
  bad.gzip_level = 10;
  EXPECT_THROW(WriteNrrd(v, dir / "a.nrrd", bad), std::invalid_argument);
  EXPECT_THROW(WriteNrrd(Volume(), dir / "a.nrrd"), std::invalid_argument);
  try {
    WriteNrrd(v, dir / "no" / "such" / "folder" / "a.nrrd");
    ADD_FAILURE() << "expected a VolumeFileError";
  } catch (const VolumeFileError& e) {
    EXPECT_THAT(e.what(), ContainsRegex("folder/a\\.nrrd: file: cannot create"));
  }
  EXPECT_TRUE(FilesIn(dir).empty());
}

TEST(NrrdWriter, ReplacesAnExistingFileWhole) {
  const fs::path dir = test::TempDir("nrrd_replace");
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity() * 1e-5;
  const Volume big = RandomVolume(VoxelType::kFloat32, {16, 16, 16}, Eigen::Vector3d::Zero(), I, 1);
  const Volume small = RandomVolume(VoxelType::kUInt8, {3, 2, 1}, Eigen::Vector3d::Zero(), I, 2);
  WriteNrrd(big, dir / "eye.nrrd");
  WriteNrrd(small, dir / "eye.nrrd");
  ExpectSameVoxels(ReadNrrd(dir / "eye.nrrd"), small);
  EXPECT_EQ(FilesIn(dir), std::set<std::string>{"eye.nrrd"});
}

// ---------------------------------------------------------------- hand-written files

TEST(NrrdReader, ByteSwapsBigEndianUint16) {
  std::string data;
  std::vector<std::uint16_t> expected;
  for (int i = 0; i < 32; ++i) {
    const auto x = static_cast<std::uint16_t>(i * 2053 + 7);
    expected.push_back(x);
    data += static_cast<char>(x >> 8);
    data += static_cast<char>(x & 0xff);
  }
  const Volume v = ReadNrrdFromMemory(
      Header().Set("type", "unsigned short").Set("endian", "big").Text() + data, "be.nrrd");
  ASSERT_EQ(v.type(), VoxelType::kUInt16);
  EXPECT_EQ(v.voxels<std::uint16_t>(), expected);
}

TEST(NrrdReader, ByteSwapsBigEndianFloatInGzip) {
  std::string data;
  std::vector<float> expected;
  for (int i = 0; i < 32; ++i) {
    const float x = 0.37f * static_cast<float>(i) - 3.0f;
    expected.push_back(x);
    std::uint32_t bits = 0;
    std::memcpy(&bits, &x, 4);
    for (int b = 3; b >= 0; --b) data += static_cast<char>((bits >> (8 * b)) & 0xff);
  }
  const Volume v = ReadNrrdFromMemory(
      Header().Set("type", "float").Set("endian", "big").Set("encoding", "gzip").Text() +
          Gzip(data),
      "be.nrrd");
  EXPECT_EQ(v.voxels<float>(), expected);
}

TEST(NrrdReader, SkipsBytesBeforeRawData) {
  const Volume v = ReadNrrdFromMemory(Header().Set("byte skip", "5").Text() + "JUNK!" + k32, "s");
  EXPECT_EQ(std::string(reinterpret_cast<const char*>(v.bytes()), 32), k32);
}

TEST(NrrdReader, ByteSkipMinusOneTakesTheLastBytes) {
  const Volume v =
      ReadNrrdFromMemory(Header().Set("byte skip", "-1").Text() + "any prefix\n" + k32, "s");
  EXPECT_EQ(std::string(reinterpret_cast<const char*>(v.bytes()), 32), k32);
}

TEST(NrrdReader, SkipsBytesAfterDecompressingGzip) {
  const Volume v = ReadNrrdFromMemory(
      Header().Set("encoding", "gz").Set("byte skip", "3").Text() + Gzip("abc" + k32), "s");
  EXPECT_EQ(std::string(reinterpret_cast<const char*>(v.bytes()), 32), k32);
}

TEST(NrrdReader, SkipsLinesBeforeDecompressing) {
  const Volume v = ReadNrrdFromMemory(
      Header().Set("encoding", "gzip").Set("line skip", "2").Text() + "one\ntwo\n" + Gzip(k32),
      "s");
  EXPECT_EQ(std::string(reinterpret_cast<const char*>(v.bytes()), 32), k32);
}

TEST(NrrdReader, ReadsConcatenatedGzipMembers) {
  const Volume v = ReadNrrdFromMemory(
      Header().Set("encoding", "gzip").Text() + Gzip(k32.substr(0, 10)) + Gzip(k32.substr(10)),
      "s");
  EXPECT_EQ(std::string(reinterpret_cast<const char*>(v.bytes()), 32), k32);
}

TEST(NrrdReader, DetachedDataFileRelativeToTheHeaderWithLineSkip) {
  const fs::path dir = test::TempDir("nrrd_detached");
  fs::create_directories(dir / "raw");
  WriteAll(dir / "raw" / "eye.dat", "VENDOR HEADER\nline 2\nline 3\n" + k32);
  WriteAll(dir / "eye.nhdr", Header().Set("data file", "raw/eye.dat").Set("line skip", "3").Text());
  const Volume v = ReadNrrd(dir / "eye.nhdr");  // the working folder is not `dir`
  EXPECT_EQ(std::string(reinterpret_cast<const char*>(v.bytes()), 32), k32);
}

TEST(NrrdReader, DetachedHeaderNeedsNoBlankLine) {
  const fs::path dir = test::TempDir("nrrd_detached_no_blank");
  WriteAll(dir / "eye.raw", k32);
  std::string text = Header().Set("data file", "eye.raw").Text();
  text.pop_back();  // drop the blank line: the header ends with the file
  WriteAll(dir / "eye.nhdr", text);
  EXPECT_EQ(std::string(reinterpret_cast<const char*>(ReadNrrd(dir / "eye.nhdr").bytes()), 32),
            k32);
}

TEST(NrrdReader, SpacingsWithoutSpacePlaceAxesAlongM) {
  const Volume v = ReadNrrdFromMemory(Header().Drop("space")
                                              .Drop("space directions")
                                              .Drop("space origin")
                                              .Set("spacings", "0.01 0.02 0.0035")
                                              .Set("units", "\"mm\" \"mm\" \"mm\"")
                                              .Text() +
                                          k32,
                                      "s");
  ExpectNear(v.directions(), Eigen::Vector3d(1e-5, 2e-5, 3.5e-6).asDiagonal().toDenseMatrix(),
             1e-12);
  EXPECT_EQ(v.origin(), Eigen::Vector3d::Zero());
}

TEST(NrrdReader, ConvertsRasAndLasToLps) {
  const std::string dirs = "(1,2,3) (0,1,0) (0,0,1)";
  auto read = [&](const std::string& space) {
    return ReadNrrdFromMemory(Header().Set("space", space)
                                      .Set("space directions", dirs)
                                      .Set("space origin", "(10,20,30)")
                                      .Text() +
                                  k32,
                              "s");
  };
  const Volume ras = read("right-anterior-superior");
  ExpectNear(ras.directions().col(0), Eigen::Vector3d(-1e-3, -2e-3, 3e-3), 1e-12);
  ExpectNear(ras.origin(), Eigen::Vector3d(-10e-3, -20e-3, 30e-3), 1e-12);
  const Volume las = read("LAS");
  ExpectNear(las.directions().col(0), Eigen::Vector3d(-1e-3, 2e-3, 3e-3), 1e-12);
  const Volume scanner = read("scanner-xyz");
  ExpectNear(scanner.directions().col(0), Eigen::Vector3d(1e-3, 2e-3, 3e-3), 1e-12);
  const Volume plain = ReadNrrdFromMemory(
      Header().Drop("space").Set("space dimension", "3").Set("space directions", dirs).Text() + k32,
      "s");
  ExpectNear(plain.directions().col(0), Eigen::Vector3d(1e-3, 2e-3, 3e-3), 1e-12);
}

TEST(NrrdReader, AcceptsEveryNrrdSpellingOfTheTypes) {
  const std::vector<std::pair<std::string, NrrdType>> spellings = {
      {"uchar", NrrdType::kUInt8},
      {"unsigned char", NrrdType::kUInt8},
      {"uint8", NrrdType::kUInt8},
      {"uint8_t", NrrdType::kUInt8},
      {"ushort", NrrdType::kUInt16},
      {"unsigned short", NrrdType::kUInt16},
      {"unsigned short int", NrrdType::kUInt16},
      {"uint16", NrrdType::kUInt16},
      {"uint16_t", NrrdType::kUInt16},
      {"float", NrrdType::kFloat32},
      {"double", NrrdType::kFloat64},
  };
  for (const auto& [name, type] : spellings) {
    EXPECT_EQ(ParseNrrdHeader(Header().Set("type", name).Text(), "t").type, type) << name;
  }
}

TEST(NrrdReader, AcceptsMagicsOneToFive) {
  for (int n = 1; n <= 5; ++n) {
    const std::string magic = "NRRD000" + std::to_string(n);
    EXPECT_EQ(ParseNrrdHeader(Header().Magic(magic).Text(), "t").version, n) << magic;
  }
}

TEST(NrrdReader, ConvertsDoubleToFloat) {
  std::string data;
  for (int i = 0; i < 32; ++i) {
    const double x = 0.125 * i - 1.0;  // exact in float
    data.append(reinterpret_cast<const char*>(&x), 8);
  }
  const Volume v = ReadNrrdFromMemory(Header().Set("type", "double").Text() + data, "d");
  ASSERT_EQ(v.type(), VoxelType::kFloat32);
  for (int i = 0; i < 32; ++i) EXPECT_EQ(v.voxels<float>()[i], 0.125f * i - 1.0f);
}

TEST(NrrdReader, IgnoresCommentsAndKeyValuePairsAndAcceptsCrLf) {
  std::string text = Header().Text();
  text.insert(text.find('\n') + 1, "# a comment\nscanner:=Telesto: TEL320\n");
  std::string crlf;
  for (const char c : text) crlf += c == '\n' ? std::string("\r\n") : std::string(1, c);
  const NrrdHeader h = ParseNrrdHeader(crlf + k32, "c");
  EXPECT_EQ(h.data_offset, crlf.size());
  EXPECT_EQ(h.sizes, (std::vector<std::int64_t>{4, 4, 2}));
  EXPECT_EQ(
      std::string(reinterpret_cast<const char*>(ReadNrrdFromMemory(crlf + k32, "c").bytes()), 32),
      k32);
}

// ---------------------------------------------------------------- errors

TEST(NrrdErrors, SizesNameTheFieldAndValue) {
  EXPECT_THAT(ErrorOf(Header().Set("sizes", "512 0 12").Text()),
              Eq("eye.nrrd: field 'sizes': expected 3 positive integers, got \"512 0 12\""));
  for (const char* bad :
       {"4 4", "4 4 2 1", "4 -4 2", "4 x 2", "4 4 2.5", "", "99999999999999999999 1 1"}) {
    EXPECT_THAT(ErrorOf(Header().Set("sizes", bad).Text()),
                ContainsRegex("^eye\\.nrrd: field 'sizes': expected 3 positive integers"))
        << bad;
  }
  for (const char* huge :
       {"100000 100000 100000", "9223372036854775807 9223372036854775807 2", "2048 2048 4097"}) {
    EXPECT_THAT(ErrorOf(Header().Set("sizes", huge).Text()),
                ContainsRegex("^eye\\.nrrd: field 'sizes': .* more data than the 16 GiB"))
        << huge;
  }
  // 16 GiB of uint8 passes the parser but not the data check: nothing is allocated for it.
  EXPECT_THAT(ErrorOf(Header().Set("sizes", "4096 4096 1024").Text() + k32),
              ContainsRegex("^eye\\.nrrd: data: file ends after 32 of 17179869184 bytes"));
}

TEST(NrrdErrors, MissingRequiredFields) {
  for (const char* field : {"type", "dimension", "sizes", "encoding"}) {
    EXPECT_THAT(ErrorOf(Header().Drop(field).Text() + k32),
                ContainsRegex(std::string("^eye\\.nrrd: field '") + field + "': missing"))
        << field;
  }
  EXPECT_THAT(ErrorOf(Header().Set("type", "uint16").Drop("endian").Text() + k32 + k32),
              ContainsRegex("^eye\\.nrrd: field 'endian': missing"));
  EXPECT_THAT(ErrorOf(Header().Drop("space directions").Text() + k32),
              ContainsRegex("^eye\\.nrrd: field 'space directions': missing"));
}

TEST(NrrdErrors, UnsupportedTypeEncodingDimension) {
  EXPECT_THAT(ErrorOf(Header().Set("type", "int32").Text()),
              ContainsRegex("^eye\\.nrrd: field 'type': unsupported type \"int32\""));
  EXPECT_THAT(ErrorOf(Header().Set("type", "block").Text()),
              ContainsRegex("^eye\\.nrrd: field 'type': unsupported type"));
  for (const char* e : {"bzip2", "ascii", "hex", "text"}) {
    EXPECT_THAT(
        ErrorOf(Header().Set("encoding", e).Text()),
        ContainsRegex(std::string("^eye\\.nrrd: field 'encoding': unsupported encoding \"") + e +
                      "\""));
  }
  EXPECT_THAT(ErrorOf(Header().Set("dimension", "4").Text()),
              ContainsRegex("^eye\\.nrrd: field 'dimension': expected 3"));
  EXPECT_THAT(ErrorOf(Header().Set("endian", "middle").Text()),
              ContainsRegex("^eye\\.nrrd: field 'endian': expected little or big"));
}

TEST(NrrdErrors, BadDirectionsAndSpace) {
  auto dirs = [](const std::string& d) {
    return ErrorOf(Header().Set("space directions", d).Text() + k32);
  };
  const std::string field = "^eye\\.nrrd: field 'space directions': ";
  EXPECT_THAT(dirs("(0.01,0,0) none (0,0,0.003)"), ContainsRegex(field + "axis 1 is 'none'"));
  EXPECT_THAT(dirs("(0.01,0,0) (nan,0,0) (0,0,0.003)"),
              ContainsRegex(field + "axis 1's .* not finite"));
  EXPECT_THAT(dirs("(0.01,0,0) (0,inf,0) (0,0,0.003)"),
              ContainsRegex(field + "axis 1's .* not finite"));
  EXPECT_THAT(dirs("(0.01,0,0) (0.02,0,0) (0,0,0.003)"), ContainsRegex(field + ".*degenerate"));
  EXPECT_THAT(dirs("(0.01,0,0) (0,0,0) (0,0,0.003)"),
              ContainsRegex(field + "axis 1 has a step of 0 mm"));
  EXPECT_THAT(dirs("(0.01,0,0) (0,0.01,0)"), ContainsRegex(field + "expected 3 vectors"));
  EXPECT_THAT(dirs("(0.01,0) (0,0.01,0) (0,0,1)"), ContainsRegex(field + "expected 3 vectors"));
  EXPECT_THAT(dirs("(0.01,0,0) (0,0.01,0) (0,0,1"), ContainsRegex(field + "expected 3 vectors"));
  EXPECT_THAT(ErrorOf(Header().Drop("space").Drop("space origin").Text() + k32),
              ContainsRegex(field + "needs field 'space'"));
  EXPECT_THAT(ErrorOf(Header().Set("space", "bogus").Text()),
              ContainsRegex("^eye\\.nrrd: field 'space': unknown space \"bogus\""));
  EXPECT_THAT(ErrorOf(Header().Set("space", "RAST").Text()),
              ContainsRegex("^eye\\.nrrd: field 'space': time-varying"));
  EXPECT_THAT(ErrorOf(Header().Drop("space").Set("space dimension", "2").Text()),
              ContainsRegex("^eye\\.nrrd: field 'space dimension': expected 3"));
  EXPECT_THAT(ErrorOf(Header().Set("space units", "\"m\" \"m\" \"m\"").Text()),
              ContainsRegex("^eye\\.nrrd: field 'space units': expected \"mm\""));
  EXPECT_THAT(ErrorOf(Header().Set("space origin", "(1,2)").Text()),
              ContainsRegex("^eye\\.nrrd: field 'space origin': expected a finite vector"));
  EXPECT_THAT(ErrorOf(Header().Set("space origin", "(1,nan,2)").Text()),
              ContainsRegex("^eye\\.nrrd: field 'space origin': expected a finite vector"));
  EXPECT_THAT(ErrorOf(Header().Set("spacings", "1 1 1").Text()),
              ContainsRegex("^eye\\.nrrd: field 'spacings': given together with"));
  EXPECT_THAT(ErrorOf(Header()
                          .Drop("space")
                          .Drop("space directions")
                          .Drop("space origin")
                          .Set("spacings", "0.01 0 0.01")
                          .Text()),
              ContainsRegex("^eye\\.nrrd: field 'spacings': expected finite non-zero"));
  EXPECT_THAT(ErrorOf(Header().Set("kinds", "RGB-color domain domain").Text()),
              ContainsRegex("^eye\\.nrrd: field 'kinds': axis 0 is of kind \"RGB-color\""));
}

TEST(NrrdErrors, BadSkipsAndDataFiles) {
  EXPECT_THAT(ErrorOf(Header().Set("byte skip", "-2").Text()),
              ContainsRegex("^eye\\.nrrd: field 'byte skip': expected a whole number"));
  EXPECT_THAT(ErrorOf(Header().Set("byte skip", "-1").Set("encoding", "gzip").Text()),
              ContainsRegex("^eye\\.nrrd: field 'byte skip': -1 .* needs encoding raw"));
  EXPECT_THAT(ErrorOf(Header().Set("line skip", "-1").Text()),
              ContainsRegex("^eye\\.nrrd: field 'line skip': expected a whole number"));
  EXPECT_THAT(ErrorOf(Header().Set("byte skip", "40").Text() + k32),
              ContainsRegex("^eye\\.nrrd: data: file ends after 32 of the 40 bytes 'byte skip'"));
  EXPECT_THAT(ErrorOf(Header().Set("line skip", "2").Text() + "one line\n" + std::string(32, 'x')),
              ContainsRegex("^eye\\.nrrd: data: file ends after 1 of the 2 lines 'line skip'"));
  EXPECT_THAT(ErrorOf(Header().Set("data file", "LIST").Text() + "a.raw\n"),
              ContainsRegex("^eye\\.nrrd: field 'data file': the LIST form .* not supported"));
  EXPECT_THAT(
      ErrorOf(Header().Set("data file", "slice%03d.raw 1 2 1").Text()),
      ContainsRegex("^eye\\.nrrd: field 'data file': the format-string form .* not supported"));
  EXPECT_THAT(ErrorOf(Header().Set("data file", "eye.raw").Text()),
              ContainsRegex("^eye\\.nrrd: field 'data file': a NRRD read from memory"));

  const fs::path dir = test::TempDir("nrrd_missing_data_file");
  WriteAll(dir / "eye.nhdr", Header().Set("data file", "gone.raw.gz").Text());
  EXPECT_THAT(
      FileErrorOf(dir / "eye.nhdr"),
      ContainsRegex(
          "eye\\.nhdr: field 'data file': cannot open \".*gone\\.raw\\.gz\": no such file"));
  EXPECT_THAT(FileErrorOf(dir / "absent.nrrd"),
              ContainsRegex("absent\\.nrrd: file: cannot open \".*absent\\.nrrd\": no such file"));
  fs::create_directories(dir / "folder.nrrd");
  EXPECT_THAT(FileErrorOf(dir / "folder.nrrd"),
              ContainsRegex("folder\\.nrrd: file: .*not a regular file"));
}

TEST(NrrdErrors, BadMagicLinesAndFieldNames) {
  EXPECT_THAT(ErrorOf("P5\n2 2\n255\n"), ContainsRegex("^eye\\.nrrd: magic: not a NRRD file"));
  EXPECT_THAT(ErrorOf(""), ContainsRegex("^eye\\.nrrd: magic: not a NRRD file"));
  EXPECT_THAT(ErrorOf(Header().Magic("NRRD0006").Text()),
              ContainsRegex("^eye\\.nrrd: magic: unsupported NRRD version \"NRRD0006\""));
  std::string text = Header().Text();
  text.insert(text.find('\n') + 1, "spacing directions: (1,0,0)\n");
  EXPECT_THAT(
      ErrorOf(text),
      ContainsRegex("^eye\\.nrrd: header line 2: unknown NRRD field \"spacing directions\""));
  text = Header().Text();
  text.insert(text.find('\n') + 1, "sizes 4 4 2\n");
  EXPECT_THAT(ErrorOf(text),
              ContainsRegex("^eye\\.nrrd: header line 2: expected \"<field>: <value>\""));
  text = Header().Text();
  text.insert(text.find('\n') + 1, "type: float\n");
  EXPECT_THAT(ErrorOf(text),
              ContainsRegex("^eye\\.nrrd: field 'type': given twice \\(header lines 2 and 3\\)"));
}

TEST(NrrdErrors, TruncatedOrSurplusRawData) {
  EXPECT_THAT(ErrorOf(Header().Set("sizes", "32 32 2").Text() + std::string(1000, 'x')),
              Eq("eye.nrrd: data: file ends after 1000 of 2048 bytes"));
  EXPECT_THAT(ErrorOf(Header().Text() + k32 + "!"),
              ContainsRegex("^eye\\.nrrd: data: file holds 33 bytes .* declares 32"));
  std::string no_blank_line = Header().Text();
  no_blank_line.pop_back();
  EXPECT_THAT(ErrorOf(no_blank_line), Eq("eye.nrrd: data: file ends after 0 of 32 bytes"));

  const fs::path dir = test::TempDir("nrrd_truncated_file");
  WriteAll(dir / "eye.nrrd", Header().Set("sizes", "32 32 2").Text() + std::string(1000, 'x'));
  EXPECT_THAT(FileErrorOf(dir / "eye.nrrd"),
              ContainsRegex("eye\\.nrrd: data: file ends after 1000 of 2048 bytes$"));
  WriteAll(dir / "eye.raw", std::string(31, 'x'));
  WriteAll(dir / "eye.nhdr", Header().Set("data file", "eye.raw").Text());
  EXPECT_THAT(FileErrorOf(dir / "eye.nhdr"),
              ContainsRegex("eye\\.nhdr: data \\(eye\\.raw\\): file ends after 31 of 32 bytes$"));
}

TEST(NrrdErrors, TruncatedCorruptOrSurplusGzip) {
  const std::string header = Header().Set("sizes", "32 32 2").Set("encoding", "gzip").Text();
  const std::string data = RandomBytes(2048, 5);  // incompressible: stream length ∝ data
  const std::string gz = Gzip(data);
  EXPECT_THAT(ErrorOf(header + gz.substr(0, gz.size() / 2)),
              ContainsRegex("^eye\\.nrrd: data: gzip stream ends after [0-9]+ of 2048 bytes"));
  EXPECT_THAT(ErrorOf(header + gz.substr(0, gz.size() - 4)),
              ContainsRegex("^eye\\.nrrd: data: gzip stream is truncated"));
  std::string flipped = gz;
  flipped[gz.size() / 2] = static_cast<char>(flipped[gz.size() / 2] ^ 0x10);
  EXPECT_THAT(ErrorOf(header + flipped),
              ContainsRegex("^eye\\.nrrd: data: gzip stream is corrupt .*incorrect data check"));
  std::string bad_magic = gz;
  bad_magic[0] = 'X';
  EXPECT_THAT(ErrorOf(header + bad_magic),
              ContainsRegex("^eye\\.nrrd: data: gzip stream is corrupt"));
  EXPECT_THAT(ErrorOf(header + gz + "trailing"),
              ContainsRegex("^eye\\.nrrd: data: gzip stream is corrupt"));
  EXPECT_THAT(ErrorOf(header + Gzip(data + "x")),
              ContainsRegex("^eye\\.nrrd: data: gzip stream holds more than the 2048 bytes"));
  EXPECT_THAT(
      ErrorOf(Header().Set("sizes", "1024 1024 64").Set("encoding", "gzip").Text() +
              Gzip(std::string(100, '\0'))),
      ContainsRegex("^eye\\.nrrd: data: gzip data of [0-9]+ bytes cannot hold the 67108864 bytes"));
}

// ---------------------------------------------------------------- height maps

HeightMap RandomHeightMap(unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> depth(-3e-3f, 3e-3f);
  HeightMap map;
  map.sizes = {23, 9};
  const Eigen::Matrix3d R =
      Eigen::AngleAxisd(0.4, Eigen::Vector3d(0.2, -1, 0.5).normalized()).matrix();
  map.directions.col(0) = R * Eigen::Vector3d(11e-6, 0, 0);
  map.directions.col(1) = R * Eigen::Vector3d(0, 37e-6, 0);
  map.origin = Eigen::Vector3d(-2e-3, 1.5e-3, 0.25e-3);
  map.values.resize(23 * 9);
  for (float& v : map.values) v = depth(rng);
  for (std::size_t i = 0; i < map.values.size(); i += 5) map.values[i] = std::nanf("");
  return map;
}

TEST(HeightMapNrrd, RoundTripKeepsNanAndGeometry) {
  const fs::path dir = test::TempDir("height_map_round_trip");
  const HeightMap map = RandomHeightMap(11);
  for (const auto encoding : {NrrdEncoding::kRaw, NrrdEncoding::kGzip}) {
    NrrdWriteOptions options;
    options.encoding = encoding;
    WriteHeightMapNrrd(map, dir / "ilm.nrrd", options);
    const HeightMap r = ReadHeightMapNrrd(dir / "ilm.nrrd");
    ASSERT_EQ(r.sizes, map.sizes);
    ExpectNear(r.directions, map.directions, 1e-12);
    ExpectNear(r.origin, map.origin, 1e-12);
    ASSERT_EQ(r.values.size(), map.values.size());
    for (std::size_t i = 0; i < map.values.size(); ++i) {
      if (std::isnan(map.values[i])) {
        EXPECT_TRUE(std::isnan(r.values[i])) << i;
      } else {
        // m → mm → m in float: within two float roundings.
        EXPECT_NEAR(r.values[i], map.values[i],
                    2.5 * std::numeric_limits<float>::epsilon() * std::abs(map.values[i]))
            << i;
      }
    }
  }
}

TEST(HeightMapNrrd, FileHoldsMillimetres) {
  const fs::path dir = test::TempDir("height_map_mm");
  const HeightMap map = RandomHeightMap(12);
  NrrdWriteOptions raw;
  raw.encoding = NrrdEncoding::kRaw;
  WriteHeightMapNrrd(map, dir / "ilm.nrrd", raw);
  const std::string bytes = ReadAll(dir / "ilm.nrrd");
  const std::size_t end = bytes.find("\n\n");
  ASSERT_NE(end, std::string::npos);
  const std::string header = bytes.substr(0, end + 1);
  EXPECT_THAT(header, HasSubstr("\ndimension: 2\n"));
  EXPECT_THAT(header, HasSubstr("\nspace dimension: 3\n"));
  EXPECT_THAT(header, HasSubstr("\nsample units: mm\n"));
  EXPECT_THAT(header, HasSubstr("\nkinds: domain domain\n"));
  ASSERT_EQ(bytes.size() - end - 2, map.values.size() * 4);
  for (std::size_t i = 0; i < map.values.size(); ++i) {
    float mm = 0.0f;
    std::memcpy(&mm, bytes.data() + end + 2 + 4 * i, 4);
    if (std::isnan(map.values[i])) {
      EXPECT_TRUE(std::isnan(mm));
    } else {
      EXPECT_NEAR(mm, map.values[i] * 1e3f, 1e-6f * std::abs(map.values[i] * 1e3f)) << i;
    }
  }
}

TEST(HeightMapNrrd, ReadsAHandWrittenMap) {
  const std::string header =
      "NRRD0004\ntype: double\ndimension: 2\nspace dimension: 3\nsizes: 2 1\n"
      "space directions: (0.01,0,0) (0,0.02,0)\nendian: little\nencoding: raw\n"
      "space origin: (1,2,3)\nsample units: mm\n\n";
  const double values[2] = {0.5, std::nan("")};
  const HeightMap m = ReadHeightMapNrrdFromMemory(
      header + std::string(reinterpret_cast<const char*>(values), sizeof(values)), "ilm.nrrd");
  EXPECT_FLOAT_EQ(m.at(0, 0), 0.5e-3f);
  EXPECT_TRUE(std::isnan(m.at(1, 0)));
  ExpectNear(m.directions.col(1), Eigen::Vector3d(0, 2e-5, 0), 1e-12);
  ExpectNear(m.origin, Eigen::Vector3d(1e-3, 2e-3, 3e-3), 1e-12);
}

TEST(HeightMapNrrd, ErrorsNameFileAndField) {
  const std::string base =
      "NRRD0004\ntype: float\ndimension: 2\nspace dimension: 3\nsizes: 2 1\n"
      "space directions: (0.01,0,0) (0,0.02,0)\nendian: little\nencoding: raw\n";
  const std::string data(8, '\0');
  auto error = [](const std::string& bytes) {
    try {
      (void)ReadHeightMapNrrdFromMemory(bytes, "ilm.nrrd");
    } catch (const VolumeFileError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_THAT(error(base + "\n" + data),
              ContainsRegex("^ilm\\.nrrd: field 'sample units': missing"));
  EXPECT_THAT(error(base + "sample units: um\n\n" + data),
              ContainsRegex("^ilm\\.nrrd: field 'sample units': expected \"mm\", got \"um\""));
  EXPECT_THAT(error(Header().Text() + k32),
              ContainsRegex("^ilm\\.nrrd: field 'dimension': expected 2"));
  EXPECT_THAT(ErrorOf(base + "sample units: mm\n\n" + data),
              ContainsRegex("^eye\\.nrrd: field 'dimension': expected 3 for a volume, got 2"));
  EXPECT_THAT(error(std::string(base).replace(base.find("float"), 5, "uint8") +
                    "sample units: mm\n\n" + std::string(2, '\0')),
              ContainsRegex("^ilm\\.nrrd: field 'type': a height map holds float or double"));
  HeightMap bad;
  bad.sizes = {2, 2};
  bad.values = {1, 2, 3};
  EXPECT_THROW(WriteHeightMapNrrd(bad, test::TempDir("hm_bad") / "x.nrrd"), std::invalid_argument);
}

}  // namespace
}  // namespace sclera
