#include "geometry/oct/nrrd.h"

#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <system_error>
#include <utility>

#include <zlib.h>

#include <Eigen/Geometry>
#include <Eigen/LU>

namespace sclera {

// Volume's bytes are in host order and the writer says "endian: little".
static_assert(std::endian::native == std::endian::little, "sclera assumes a little-endian host");

namespace {

constexpr double kMmToM = 1e-3;
constexpr double kMToMm = 1e3;
// A header longer than this without its ending blank line is not a NRRD header.
constexpr std::size_t kMaxHeaderBytes = std::size_t{1} << 20;
// Deflate cannot compress by more than 1032:1 (zlib's documented limit), so gzip data of n
// bytes cannot hold more than about 1032·n bytes: a header that claims more is rejected before
// its samples are allocated.
constexpr std::uint64_t kMaxDeflateRatio = 1032;
constexpr std::uint64_t kDeflateSlack = 1024;
// Steps outside [1 pm, 1 km] are not a sampling grid (and risk overflow in products).
constexpr double kMinStep = 1e-12;
constexpr double kMaxStep = 1e3;

std::string Lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) {
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  }
  return out;
}

bool IsSpace(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\v'; }

std::string_view Trim(std::string_view s) {
  while (!s.empty() && IsSpace(s.front())) s.remove_prefix(1);
  while (!s.empty() && IsSpace(s.back())) s.remove_suffix(1);
  return s;
}

// `s` in double quotes for a message: non-printable bytes escaped, long values cut.
std::string Quote(std::string_view s) {
  constexpr std::size_t kMaxShown = 80;
  std::string out = "\"";
  for (std::size_t i = 0; i < s.size() && i < kMaxShown; ++i) {
    const auto c = static_cast<unsigned char>(s[i]);
    if (c == '"' || c == '\\') {
      out += '\\';
      out += static_cast<char>(c);
    } else if (c >= 0x20 && c < 0x7f) {
      out += static_cast<char>(c);
    } else {
      static constexpr char kHex[] = "0123456789abcdef";
      out += "\\x";
      out += kHex[c >> 4];
      out += kHex[c & 15];
    }
  }
  if (s.size() > kMaxShown) out += "...";
  return out + "\"";
}

std::string FormatDouble(double x) {
  std::array<char, 64> buf{};
  const auto [end, ec] = std::to_chars(buf.data(), buf.data() + buf.size(), x);
  return std::string(buf.data(), ec == std::errc() ? end : buf.data());
}

std::string FormatVector(const Eigen::Vector3d& v) {
  return "(" + FormatDouble(v.x()) + "," + FormatDouble(v.y()) + "," + FormatDouble(v.z()) + ")";
}

std::string FieldWhere(std::string_view field) { return "field '" + std::string(field) + "'"; }

[[noreturn]] void FailField(const std::string& file, std::string_view field,
                            const std::string& problem) {
  throw VolumeFileError(file, FieldWhere(field), problem);
}

std::optional<std::int64_t> ParseInt(std::string_view s) {
  s = Trim(s);
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  if (s.empty()) return std::nullopt;
  std::int64_t v = 0;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || end != s.data() + s.size()) return std::nullopt;
  return v;
}

// A decimal number; "nan" and "inf" parse (callers decide whether they are allowed).
std::optional<double> ParseDouble(std::string_view s) {
  s = Trim(s);
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  if (s.empty()) return std::nullopt;
  double v = 0.0;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || end != s.data() + s.size()) return std::nullopt;
  return v;
}

// Splits at whitespace, keeping "(…)" vectors and "…" strings whole; nullopt when a
// parenthesis or quote is not closed.
std::optional<std::vector<std::string_view>> Tokens(std::string_view v) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  while (i < v.size()) {
    if (IsSpace(v[i])) {
      ++i;
      continue;
    }
    const std::size_t start = i;
    if (v[i] == '(' || v[i] == '"') {
      const char close = v[i] == '(' ? ')' : '"';
      const std::size_t end = v.find(close, i + 1);
      if (end == std::string_view::npos) return std::nullopt;
      i = end + 1;
    } else {
      while (i < v.size() && !IsSpace(v[i])) ++i;
    }
    out.push_back(v.substr(start, i - start));
  }
  return out;
}

std::string_view Unquote(std::string_view s) {
  if (s.size() >= 2 && s.front() == '"' && s.back() == '"') return s.substr(1, s.size() - 2);
  return s;
}

// "(x,y,z)": three numbers (perhaps not finite).
std::optional<Eigen::Vector3d> ParseVector3(std::string_view token) {
  token = Trim(token);
  if (token.size() < 2 || token.front() != '(' || token.back() != ')') return std::nullopt;
  token = token.substr(1, token.size() - 2);
  Eigen::Vector3d v;
  for (int k = 0; k < 3; ++k) {
    const std::size_t comma = token.find(',');
    const bool last = k == 2;
    if (last != (comma == std::string_view::npos)) return std::nullopt;
    const auto x = ParseDouble(last ? token : token.substr(0, comma));
    if (!x) return std::nullopt;
    v[k] = *x;
    if (!last) token.remove_prefix(comma + 1);
  }
  return v;
}

std::optional<NrrdType> TypeFromName(std::string_view name) {
  const std::string n = Lower(Trim(name));
  if (n == "uchar" || n == "unsigned char" || n == "uint8" || n == "uint8_t") {
    return NrrdType::kUInt8;
  }
  if (n == "ushort" || n == "unsigned short" || n == "unsigned short int" || n == "uint16" ||
      n == "uint16_t") {
    return NrrdType::kUInt16;
  }
  if (n == "float") return NrrdType::kFloat32;
  if (n == "double") return NrrdType::kFloat64;
  return std::nullopt;
}

// The space's dimension and the sign flips that take its coordinates to LPS (as ITK does).
struct SpaceInfo {
  int dimension = 0;
  Eigen::Vector3d to_lps = Eigen::Vector3d::Ones();
};

std::optional<SpaceInfo> SpaceFromName(std::string_view name) {
  const std::string n = Lower(Trim(name));
  if (n == "left-posterior-superior" || n == "lps" || n == "scanner-xyz" ||
      n == "3d-right-handed" || n == "3d-left-handed") {
    return SpaceInfo{3, Eigen::Vector3d(1, 1, 1)};
  }
  if (n == "right-anterior-superior" || n == "ras") return SpaceInfo{3, Eigen::Vector3d(-1, -1, 1)};
  if (n == "left-anterior-superior" || n == "las") return SpaceInfo{3, Eigen::Vector3d(-1, 1, 1)};
  if (n == "right-anterior-superior-time" || n == "rast" || n == "left-anterior-superior-time" ||
      n == "last" || n == "left-posterior-superior-time" || n == "lpst" ||
      n == "scanner-xyz-time" || n == "3d-right-handed-time" || n == "3d-left-handed-time") {
    return SpaceInfo{4, Eigen::Vector3d::Ones()};
  }
  return std::nullopt;
}

// Canonical field names, with the spellings without blanks that teem and pynrrd also accept.
std::optional<std::string> CanonicalField(std::string_view name) {
  static const std::map<std::string, std::string, std::less<>> kFields = {
      {"dimension", "dimension"},
      {"type", "type"},
      {"block size", "block size"},
      {"blocksize", "block size"},
      {"encoding", "encoding"},
      {"endian", "endian"},
      {"content", "content"},
      {"min", "min"},
      {"max", "max"},
      {"old min", "old min"},
      {"oldmin", "old min"},
      {"old max", "old max"},
      {"oldmax", "old max"},
      {"data file", "data file"},
      {"datafile", "data file"},
      {"line skip", "line skip"},
      {"lineskip", "line skip"},
      {"byte skip", "byte skip"},
      {"byteskip", "byte skip"},
      {"number", "number"},
      {"sample units", "sample units"},
      {"sampleunits", "sample units"},
      {"sizes", "sizes"},
      {"spacings", "spacings"},
      {"thicknesses", "thicknesses"},
      {"axis mins", "axis mins"},
      {"axismins", "axis mins"},
      {"axis maxs", "axis maxs"},
      {"axismaxs", "axis maxs"},
      {"centers", "centers"},
      {"centerings", "centers"},
      {"labels", "labels"},
      {"units", "units"},
      {"kinds", "kinds"},
      {"space", "space"},
      {"space dimension", "space dimension"},
      {"space units", "space units"},
      {"space origin", "space origin"},
      {"space directions", "space directions"},
      {"measurement frame", "measurement frame"},
  };
  const auto it = kFields.find(Lower(name));
  if (it == kFields.end()) return std::nullopt;
  return it->second;
}

struct RawField {
  std::string_view value;
  int line = 0;
};

using RawFields = std::map<std::string, RawField, std::less<>>;

const RawField* Find(const RawFields& fields, std::string_view name) {
  const auto it = fields.find(name);
  return it == fields.end() ? nullptr : &it->second;
}

const RawField& Require(const RawFields& fields, std::string_view name, const std::string& file) {
  const RawField* f = Find(fields, name);
  if (f == nullptr) FailField(file, name, "missing (a NRRD header needs it)");
  return *f;
}

// The lines of the header, from the line after the magic to the blank line; fills `version`
// and `data_offset`.
RawFields SplitHeader(std::string_view text, const std::string& file, NrrdHeader* header) {
  std::size_t pos = 0;
  int line_number = 0;
  // Returns false at the end of the text; `*ended` when the line was the header's blank line.
  auto next_line = [&](std::string_view* line) {
    if (pos >= text.size()) return false;
    const std::size_t nl = text.find('\n', pos);
    const std::size_t end = nl == std::string_view::npos ? text.size() : nl;
    *line = text.substr(pos, end - pos);
    if (!line->empty() && line->back() == '\r') line->remove_suffix(1);
    pos = nl == std::string_view::npos ? text.size() : nl + 1;
    ++line_number;
    return true;
  };

  std::string_view line;
  if (!next_line(&line) || line.size() < 4 || line.substr(0, 4) != "NRRD") {
    throw VolumeFileError(file, "magic",
                          "not a NRRD file: expected a first line \"NRRD0004\" (NRRD0001 to "
                          "NRRD0005), got " +
                              Quote(line));
  }
  if (line.size() != 8 || line.substr(4, 3) != "000" || line[7] < '1' || line[7] > '5') {
    throw VolumeFileError(
        file, "magic",
        "unsupported NRRD version " + Quote(line) + "; expected NRRD0001 to NRRD0005");
  }
  header->version = line[7] - '0';

  RawFields fields;
  header->data_offset = text.size();
  while (next_line(&line)) {
    if (line.empty()) {
      header->data_offset = pos;
      break;
    }
    if (line.front() == '#') continue;
    const std::size_t colon = line.find(':');
    if (colon != std::string_view::npos && colon + 1 < line.size() && line[colon + 1] == '=') {
      continue;  // key:=value pairs carry no geometry
    }
    const std::string where = "header line " + std::to_string(line_number);
    if (colon == std::string_view::npos || colon + 1 >= line.size() || line[colon + 1] != ' ') {
      throw VolumeFileError(
          file, where, "expected \"<field>: <value>\" or \"<key>:=<value>\", got " + Quote(line));
    }
    const std::string_view name = line.substr(0, colon);
    const auto canonical = CanonicalField(name);
    if (!canonical) {
      throw VolumeFileError(file, where, "unknown NRRD field " + Quote(name));
    }
    const std::string_view value = Trim(line.substr(colon + 2));
    const auto [it, inserted] = fields.emplace(*canonical, RawField{value, line_number});
    if (!inserted) {
      FailField(file, *canonical,
                "given twice (header lines " + std::to_string(it->second.line) + " and " +
                    std::to_string(line_number) + ")");
    }
    if (*canonical == "data file") {
      const std::string v = Lower(value);
      if (v == "list" || v.starts_with("list ")) {
        FailField(file, "data file",
                  "the LIST form (several data files) is not supported; use one data file");
      }
      // The format-string form: "<format with %d> <min> <max> <step> [<subdim>]".
      const auto tokens = Tokens(value);
      if (value.find('%') != std::string_view::npos && tokens && tokens->size() >= 4 &&
          ParseInt((*tokens)[1]) && ParseInt((*tokens)[2]) && ParseInt((*tokens)[3])) {
        FailField(file, "data file",
                  "the format-string form " + Quote(value) +
                      " (several data files) is not supported; use one data file");
      }
    }
  }
  return fields;
}

// Linear independence test shared with Volume::set_directions, plus bounds on each step.
void CheckSteps(const std::vector<Eigen::Vector3d>& steps, const std::string& file,
                std::string_view field) {
  double scale = 1.0;
  for (std::size_t a = 0; a < steps.size(); ++a) {
    const double n = steps[a].norm();
    if (!std::isfinite(n) || n < kMinStep || n > kMaxStep) {
      FailField(file, field,
                "axis " + std::to_string(a) + " has a step of " + FormatDouble(n * kMToMm) +
                    " mm; expected a finite step between 1e-9 mm and 1e6 mm");
    }
    scale *= n;
  }
  double measure = 0.0;
  if (steps.size() == 3) {
    Eigen::Matrix3d d;
    for (int a = 0; a < 3; ++a) d.col(a) = steps[a];
    measure = std::abs(d.determinant());
  } else if (steps.size() == 2) {
    measure = steps[0].cross(steps[1]).norm();
  }
  if (!(measure >= 1e-9 * scale)) {
    FailField(file, field, "the axes' directions are degenerate (not linearly independent)");
  }
}

}  // namespace

int NrrdTypeSize(NrrdType type) {
  switch (type) {
    case NrrdType::kUInt8:
      return 1;
    case NrrdType::kUInt16:
      return 2;
    case NrrdType::kFloat32:
      return 4;
    case NrrdType::kFloat64:
      return 8;
  }
  return 0;
}

std::int64_t NrrdHeader::sample_count() const {
  std::int64_t n = sizes.empty() ? 0 : 1;
  for (const std::int64_t s : sizes) n *= s;
  return n;
}

std::uint64_t NrrdHeader::data_bytes() const {
  return static_cast<std::uint64_t>(sample_count()) *
         static_cast<std::uint64_t>(NrrdTypeSize(type));
}

NrrdHeader ParseNrrdHeader(std::string_view text, const std::string& file) {
  NrrdHeader h;
  const RawFields fields = SplitHeader(text, file, &h);

  // dimension
  {
    const RawField& f = Require(fields, "dimension", file);
    const auto d = ParseInt(f.value);
    if (!d || (*d != 2 && *d != 3)) {
      FailField(file, "dimension",
                "expected 3 (a volume) or 2 (a height map), got " + Quote(f.value));
    }
    h.dimension = static_cast<int>(*d);
  }
  const std::string dim_text = std::to_string(h.dimension);

  // type
  {
    const RawField& f = Require(fields, "type", file);
    const auto t = TypeFromName(f.value);
    if (!t) {
      FailField(file, "type",
                "unsupported type " + Quote(f.value) +
                    "; expected uint8 (uchar, unsigned char), uint16 (ushort, unsigned short), "
                    "float or double");
    }
    h.type = *t;
  }

  // sizes
  {
    const RawField& f = Require(fields, "sizes", file);
    const auto tokens = Tokens(f.value);
    const std::string expected = "expected " + dim_text + " positive integers, got ";
    if (!tokens || tokens->size() != static_cast<std::size_t>(h.dimension)) {
      FailField(file, "sizes", expected + Quote(f.value));
    }
    std::uint64_t count = 1;
    for (const std::string_view t : *tokens) {
      const auto s = ParseInt(t);
      if (!s || *s <= 0) FailField(file, "sizes", expected + Quote(f.value));
      if (__builtin_mul_overflow(count, static_cast<std::uint64_t>(*s), &count) ||
          count > kMaxNrrdDataBytes) {
        FailField(file, "sizes", Quote(f.value) + " is more data than the 16 GiB sclera reads");
      }
      h.sizes.push_back(*s);
    }
    if (h.data_bytes() > kMaxNrrdDataBytes) {
      FailField(file, "sizes",
                Quote(f.value) + " of " + std::to_string(NrrdTypeSize(h.type)) +
                    "-byte samples is more data than the 16 GiB sclera reads");
    }
  }

  // encoding
  {
    const RawField& f = Require(fields, "encoding", file);
    const std::string e = Lower(f.value);
    if (e == "raw") {
      h.encoding = NrrdEncoding::kRaw;
    } else if (e == "gzip" || e == "gz") {
      h.encoding = NrrdEncoding::kGzip;
    } else {
      FailField(file, "encoding",
                "unsupported encoding " + Quote(f.value) + "; expected raw or gzip");
    }
  }

  // endian: needed when a sample has more than one byte.
  if (const RawField* f = Find(fields, "endian")) {
    const std::string e = Lower(f->value);
    if (e == "little") {
      h.endian = std::endian::little;
    } else if (e == "big") {
      h.endian = std::endian::big;
    } else {
      FailField(file, "endian", "expected little or big, got " + Quote(f->value));
    }
  } else if (NrrdTypeSize(h.type) > 1) {
    FailField(file, "endian", "missing (needed for samples of more than one byte)");
  }

  // space, space dimension
  SpaceInfo space;
  if (const RawField* f = Find(fields, "space")) {
    const auto s = SpaceFromName(f->value);
    if (!s) {
      FailField(file, "space",
                "unknown space " + Quote(f->value) +
                    "; expected e.g. left-posterior-superior or scanner-xyz");
    }
    if (s->dimension != 3) {
      FailField(
          file, "space",
          "time-varying space " + Quote(f->value) + " is not supported; expected a 3-D space");
    }
    space = *s;
  }
  if (const RawField* f = Find(fields, "space dimension")) {
    const auto d = ParseInt(f->value);
    if (!d || *d != 3) FailField(file, "space dimension", "expected 3, got " + Quote(f->value));
    if (space.dimension != 0 && space.dimension != *d) {
      FailField(file, "space dimension", "disagrees with field 'space'");
    }
    space.dimension = 3;
  }
  const bool has_space = space.dimension == 3;

  // space directions, spacings
  const RawField* directions = Find(fields, "space directions");
  const RawField* spacings = Find(fields, "spacings");
  if (directions != nullptr) {
    if (!has_space) {
      FailField(file, "space directions", "needs field 'space' or 'space dimension: 3'");
    }
    const auto tokens = Tokens(directions->value);
    const std::string expected = "expected " + dim_text + " vectors such as (0.01,0,0) in mm, got ";
    if (!tokens || tokens->size() != static_cast<std::size_t>(h.dimension)) {
      FailField(file, "space directions", expected + Quote(directions->value));
    }
    for (std::size_t a = 0; a < tokens->size(); ++a) {
      if (Lower((*tokens)[a]) == "none") {
        FailField(file, "space directions",
                  "axis " + std::to_string(a) +
                      " is 'none'; every axis must be a spatial axis with a direction");
      }
      const auto v = ParseVector3((*tokens)[a]);
      if (!v) FailField(file, "space directions", expected + Quote(directions->value));
      if (!v->allFinite()) {
        FailField(
            file, "space directions",
            "axis " + std::to_string(a) + "'s direction " + Quote((*tokens)[a]) + " is not finite");
      }
      h.directions.push_back(space.to_lps.cwiseProduct(*v) * kMmToM);
    }
    CheckSteps(h.directions, file, "space directions");
  }
  if (spacings != nullptr) {
    const auto tokens = Tokens(spacings->value);
    if (!tokens || tokens->size() != static_cast<std::size_t>(h.dimension)) {
      FailField(file, "spacings",
                "expected " + dim_text + " numbers, got " + Quote(spacings->value));
    }
    std::vector<double> s;
    for (const std::string_view t : *tokens) {
      const auto x = ParseDouble(t);
      if (!x) {
        FailField(file, "spacings",
                  "expected " + dim_text + " numbers, got " + Quote(spacings->value));
      }
      s.push_back(*x);
    }
    if (directions != nullptr) {
      if (std::any_of(s.begin(), s.end(), [](double x) { return !std::isnan(x); })) {
        FailField(file, "spacings",
                  "given together with 'space directions' (which hold the spacing); use one");
      }
    } else {
      if (has_space) {
        FailField(file, "spacings",
                  "cannot place axes in a 'space'; give 'space directions' instead");
      }
      for (int a = 0; a < h.dimension; ++a) {
        if (!std::isfinite(s[a]) || s[a] == 0.0) {
          FailField(file, "spacings",
                    "expected finite non-zero spacings in mm, got " + Quote(spacings->value));
        }
        h.directions.push_back(Eigen::Vector3d::Unit(a) * s[a] * kMmToM);
      }
      CheckSteps(h.directions, file, "spacings");
    }
  }
  if (h.directions.empty()) {
    FailField(file, "space directions",
              "missing: the samples need 'space directions' (or 'spacings') to be placed in M");
  }

  // space origin
  if (const RawField* f = Find(fields, "space origin")) {
    if (!has_space) FailField(file, "space origin", "needs field 'space' or 'space dimension: 3'");
    const auto v = ParseVector3(f->value);
    if (!v || !v->allFinite()) {
      FailField(file, "space origin",
                "expected a finite vector such as (0,0,0) in mm, got " + Quote(f->value));
    }
    h.origin = space.to_lps.cwiseProduct(*v) * kMmToM;
  }

  // space units and per-axis units: sclera reads millimetres (what 3D Slicer assumes).
  if (const RawField* f = Find(fields, "space units")) {
    if (!has_space) FailField(file, "space units", "needs field 'space' or 'space dimension: 3'");
    const auto tokens = Tokens(f->value);
    if (!tokens || tokens->size() != 3 ||
        std::any_of(tokens->begin(), tokens->end(),
                    [](std::string_view t) { return Lower(Unquote(t)) != "mm"; })) {
      FailField(file, "space units", "expected \"mm\" \"mm\" \"mm\", got " + Quote(f->value));
    }
  }
  if (const RawField* f = Find(fields, "units")) {
    const auto tokens = Tokens(f->value);
    if (!tokens || tokens->size() != static_cast<std::size_t>(h.dimension) ||
        std::any_of(tokens->begin(), tokens->end(), [](std::string_view t) {
          const std::string u = Lower(Unquote(t));
          return u != "mm" && !u.empty() && u != "???";
        })) {
      FailField(file, "units", "expected " + dim_text + " times \"mm\", got " + Quote(f->value));
    }
  }

  // kinds
  if (const RawField* f = Find(fields, "kinds")) {
    const auto tokens = Tokens(f->value);
    if (!tokens || tokens->size() != static_cast<std::size_t>(h.dimension)) {
      FailField(file, "kinds", "expected " + dim_text + " kinds, got " + Quote(f->value));
    }
    for (std::size_t a = 0; a < tokens->size(); ++a) {
      const std::string k = Lower((*tokens)[a]);
      if (k != "domain" && k != "space" && k != "???" && k != "none") {
        FailField(file, "kinds",
                  "axis " + std::to_string(a) + " is of kind " + Quote((*tokens)[a]) +
                      "; only spatial axes (domain, space) are supported");
      }
      h.kinds.push_back(k);
    }
  }

  // line skip, byte skip
  if (const RawField* f = Find(fields, "line skip")) {
    const auto n = ParseInt(f->value);
    if (!n || *n < 0) {
      FailField(file, "line skip", "expected a whole number >= 0, got " + Quote(f->value));
    }
    h.line_skip = *n;
  }
  if (const RawField* f = Find(fields, "byte skip")) {
    const auto n = ParseInt(f->value);
    if (!n || *n < -1) {
      FailField(file, "byte skip", "expected a whole number >= 0 (or -1), got " + Quote(f->value));
    }
    if (*n == -1 && h.encoding != NrrdEncoding::kRaw) {
      FailField(file, "byte skip", "-1 (data at the end of the file) needs encoding raw");
    }
    h.byte_skip = *n;
  }

  if (const RawField* f = Find(fields, "data file")) {
    if (f->value.empty()) FailField(file, "data file", "empty file name");
    h.data_file = std::string(f->value);
  }
  if (const RawField* f = Find(fields, "sample units")) {
    h.sample_units = std::string(Unquote(f->value));
  }
  return h;
}

namespace {

// A sequential source of bytes with a known size: a file or a block of memory.
class ByteSource {
 public:
  virtual ~ByteSource() = default;
  /// Reads up to n bytes; fewer only at the end.
  virtual std::size_t Read(std::uint8_t* dst, std::size_t n) = 0;
  [[nodiscard]] virtual std::uint64_t size() const = 0;
  [[nodiscard]] virtual std::uint64_t position() const = 0;
  /// Moves to `pos` <= size().
  virtual void Seek(std::uint64_t pos) = 0;
};

class MemorySource final : public ByteSource {
 public:
  explicit MemorySource(std::string_view bytes) : bytes_(bytes) {}
  std::size_t Read(std::uint8_t* dst, std::size_t n) override {
    const std::size_t k = std::min<std::size_t>(n, bytes_.size() - pos_);
    if (k > 0) std::memcpy(dst, bytes_.data() + pos_, k);
    pos_ += k;
    return k;
  }
  [[nodiscard]] std::uint64_t size() const override { return bytes_.size(); }
  [[nodiscard]] std::uint64_t position() const override { return pos_; }
  void Seek(std::uint64_t pos) override { pos_ = static_cast<std::size_t>(pos); }

 private:
  std::string_view bytes_;
  std::size_t pos_ = 0;
};

struct FileCloser {
  void operator()(std::FILE* f) const { std::fclose(f); }
};
using FilePtr = std::unique_ptr<std::FILE, FileCloser>;

class FileSource final : public ByteSource {
 public:
  // `label` and `where` name the file in errors.
  FileSource(const std::filesystem::path& path, const std::string& label, const std::string& where)
      : label_(label), where_(where) {
    std::error_code ec;
    const auto status = std::filesystem::status(path, ec);
    if (status.type() == std::filesystem::file_type::not_found) {
      throw VolumeFileError(label, where, "cannot open " + Quote(path.string()) + ": no such file");
    }
    if (ec) {
      throw VolumeFileError(label, where,
                            "cannot open " + Quote(path.string()) + ": " + ec.message());
    }
    // Devices and pipes could block or never end.
    if (status.type() != std::filesystem::file_type::regular) {
      throw VolumeFileError(label, where,
                            "cannot open " + Quote(path.string()) + ": not a regular file");
    }
    file_.reset(std::fopen(path.c_str(), "rb"));
    if (!file_) {
      throw VolumeFileError(label, where,
                            "cannot open " + Quote(path.string()) + ": " + std::strerror(errno));
    }
    if (fseeko(file_.get(), 0, SEEK_END) != 0) ThrowIoError();
    const off_t end = ftello(file_.get());
    if (end < 0 || fseeko(file_.get(), 0, SEEK_SET) != 0) ThrowIoError();
    size_ = static_cast<std::uint64_t>(end);
  }
  std::size_t Read(std::uint8_t* dst, std::size_t n) override {
    const std::size_t k = std::fread(dst, 1, n, file_.get());
    if (k < n && std::ferror(file_.get())) ThrowIoError();
    pos_ += k;
    return k;
  }
  [[nodiscard]] std::uint64_t size() const override { return size_; }
  [[nodiscard]] std::uint64_t position() const override { return pos_; }
  void Seek(std::uint64_t pos) override {
    if (fseeko(file_.get(), static_cast<off_t>(pos), SEEK_SET) != 0) ThrowIoError();
    pos_ = pos;
  }

 private:
  [[noreturn]] void ThrowIoError() const {
    throw VolumeFileError(label_, where_, std::string("read error: ") + std::strerror(errno));
  }
  FilePtr file_;
  std::string label_;
  std::string where_;
  std::uint64_t size_ = 0;
  std::uint64_t pos_ = 0;
};

// Where the samples are, for messages: "data", or "data (eye.raw.gz)" for a detached file.
std::string DataWhere(const NrrdHeader& h) {
  return h.data_file.empty() ? "data" : "data (" + h.data_file + ")";
}

void SkipLines(ByteSource* src, std::int64_t lines, const std::string& file,
               const std::string& where) {
  std::array<std::uint8_t, 4096> buf{};
  std::int64_t skipped = 0;
  while (skipped < lines) {
    const std::uint64_t start = src->position();
    const std::size_t n = src->Read(buf.data(), buf.size());
    if (n == 0) {
      throw VolumeFileError(file, where,
                            "file ends after " + std::to_string(skipped) + " of the " +
                                std::to_string(lines) + " lines 'line skip' skips");
    }
    for (std::size_t i = 0; i < n; ++i) {
      if (buf[i] == '\n' && ++skipped == lines) {
        src->Seek(start + i + 1);
        break;
      }
    }
  }
}

// Moves `src` (a file starting with the samples' file, positioned where the data may start)
// to the first byte of the data (raw) or of the compressed stream (gzip), and checks that the
// file can hold the declared samples, before anything is allocated for them.
void LocateData(const NrrdHeader& h, ByteSource* src, const std::string& file) {
  const std::string where = DataWhere(h);
  const std::uint64_t want = h.data_bytes();
  if (h.encoding == NrrdEncoding::kRaw && h.byte_skip == -1) {
    if (src->size() - src->position() < want) {
      throw VolumeFileError(file, where,
                            "file ends after " + std::to_string(src->size() - src->position()) +
                                " of " + std::to_string(want) + " bytes");
    }
    src->Seek(src->size() - want);
    return;
  }
  SkipLines(src, h.line_skip, file, where);
  const std::uint64_t left = src->size() - src->position();
  if (h.encoding == NrrdEncoding::kRaw) {
    const auto skip = static_cast<std::uint64_t>(h.byte_skip);
    if (skip > left) {
      throw VolumeFileError(file, where,
                            "file ends after " + std::to_string(left) + " of the " +
                                std::to_string(skip) + " bytes 'byte skip' skips");
    }
    const std::uint64_t have = left - skip;
    if (have < want) {
      throw VolumeFileError(
          file, where,
          "file ends after " + std::to_string(have) + " of " + std::to_string(want) + " bytes");
    }
    if (have > want) {
      throw VolumeFileError(file, where,
                            "file holds " + std::to_string(have) +
                                " bytes of data but the header "
                                "declares " +
                                std::to_string(want) +
                                " (sizes x type); check fields 'sizes' and 'type'");
    }
    src->Seek(src->position() + skip);
    return;
  }
  // gzip: byte skip applies to the decompressed bytes.
  const std::uint64_t need = want + static_cast<std::uint64_t>(h.byte_skip);
  if (need > kDeflateSlack && (need - kDeflateSlack) / kMaxDeflateRatio > left) {
    throw VolumeFileError(file, where,
                          "gzip data of " + std::to_string(left) + " bytes cannot hold the " +
                              std::to_string(need) +
                              " bytes the header declares; the file is truncated or field "
                              "'sizes' is wrong");
  }
}

struct InflateEnder {
  void operator()(z_stream* z) const { inflateEnd(z); }
};

// Decompresses gzip (or zlib) data from `src` into out[0, n) after skipping `skip` bytes;
// accepts concatenated gzip members and demands the stream end (checksum checked) with no
// surplus samples.
void Inflate(ByteSource* src, std::uint64_t skip, std::uint8_t* out, std::uint64_t n,
             const std::string& file, const std::string& where) {
  z_stream zs{};
  if (inflateInit2(&zs, 15 + 32) != Z_OK) {
    throw VolumeFileError(file, where, "cannot start gzip decompression");
  }
  const std::unique_ptr<z_stream, InflateEnder> guard(&zs);
  std::vector<std::uint8_t> in(std::size_t{1} << 18);
  std::vector<std::uint8_t> scratch(std::size_t{1} << 16);
  std::uint64_t produced = 0;
  bool ended = false;
  auto decompressed = [&] { return std::to_string(produced); };
  for (;;) {
    if (zs.avail_in == 0) {
      const std::size_t k = src->Read(in.data(), in.size());
      if (k == 0) break;
      zs.next_in = in.data();
      zs.avail_in = static_cast<uInt>(k);
      if (ended) {
        // Another gzip member follows the one that ended.
        if (inflateReset(&zs) != Z_OK) throw VolumeFileError(file, where, "gzip reset failed");
        ended = false;
      }
    }
    enum class Into { kSkip, kSamples, kSurplus } into;
    if (skip > 0) {
      into = Into::kSkip;
      zs.next_out = scratch.data();
      zs.avail_out = static_cast<uInt>(std::min<std::uint64_t>(skip, scratch.size()));
    } else if (produced < n) {
      into = Into::kSamples;
      zs.next_out = out + produced;
      zs.avail_out =
          static_cast<uInt>(std::min<std::uint64_t>(n - produced, std::uint64_t{1} << 30));
    } else {
      into = Into::kSurplus;
      zs.next_out = scratch.data();
      zs.avail_out = static_cast<uInt>(scratch.size());
    }
    const uInt room = zs.avail_out;
    const uInt avail_in = zs.avail_in;
    const int ret = inflate(&zs, Z_NO_FLUSH);
    const std::uint64_t got = room - zs.avail_out;
    if (into == Into::kSkip) {
      skip -= got;
    } else if (into == Into::kSamples) {
      produced += got;
    } else if (got > 0) {
      throw VolumeFileError(file, where,
                            "gzip stream holds more than the " + std::to_string(n) +
                                " bytes the header declares; check fields 'sizes' and 'type'");
    }
    if (ret == Z_STREAM_END) {
      ended = true;
      if (zs.avail_in > 0) {
        if (inflateReset(&zs) != Z_OK) throw VolumeFileError(file, where, "gzip reset failed");
        ended = false;
      }
      continue;
    }
    if (ret == Z_OK) continue;
    if (ret == Z_BUF_ERROR && zs.avail_in == 0) continue;  // needs more input
    if (ret == Z_BUF_ERROR && got == 0 && zs.avail_in == avail_in) {
      throw VolumeFileError(
          file, where,
          "gzip stream is corrupt after " + decompressed() + " decompressed bytes (no progress)");
    }
    throw VolumeFileError(
        file, where,
        "gzip stream is corrupt after " + decompressed() + " decompressed bytes (" +
            (zs.msg != nullptr ? std::string(zs.msg) : "zlib error " + std::to_string(ret)) + ")");
  }
  if (produced < n || skip > 0) {
    throw VolumeFileError(
        file, where,
        "gzip stream ends after " + decompressed() + " of " + std::to_string(n) + " bytes");
  }
  if (!ended) {
    throw VolumeFileError(file, where,
                          "gzip stream is truncated: it ends before its end marker and checksum");
  }
}

// Reads the located samples into out[0, data_bytes()), in host byte order.
void ReadSampleBytes(const NrrdHeader& h, ByteSource* src, std::uint8_t* out,
                     const std::string& file) {
  const std::string where = DataWhere(h);
  const std::uint64_t n = h.data_bytes();
  if (h.encoding == NrrdEncoding::kRaw) {
    std::uint64_t done = 0;
    while (done < n) {
      const std::size_t chunk =
          static_cast<std::size_t>(std::min<std::uint64_t>(n - done, 1 << 26));
      const std::size_t k = src->Read(out + done, chunk);
      done += k;
      if (k < chunk) {
        throw VolumeFileError(
            file, where,
            "file ends after " + std::to_string(done) + " of " + std::to_string(n) + " bytes");
      }
    }
  } else {
    Inflate(src, static_cast<std::uint64_t>(h.byte_skip), out, n, file, where);
  }
  const int size = NrrdTypeSize(h.type);
  if (size > 1 && h.endian != std::endian::native) {
    const std::uint64_t count = n / static_cast<std::uint64_t>(size);
    for (std::uint64_t i = 0; i < count; ++i) std::reverse(out + i * size, out + (i + 1) * size);
  }
}

// Reads the samples into `out` (resized to the sample count) as float, converting doubles.
void ReadFloatSamples(const NrrdHeader& h, ByteSource* src, std::vector<float>* out,
                      const std::string& file) {
  const auto count = static_cast<std::size_t>(h.sample_count());
  if (h.type == NrrdType::kFloat32) {
    out->assign(count, 0.0f);
    ReadSampleBytes(h, src, reinterpret_cast<std::uint8_t*>(out->data()), file);
  } else {
    std::vector<double> d(count);
    ReadSampleBytes(h, src, reinterpret_cast<std::uint8_t*>(d.data()), file);
    out->resize(count);
    std::transform(d.begin(), d.end(), out->begin(),
                   [](double x) { return static_cast<float>(x); });
  }
}

// Text from the start of a file to its header's blank line (or the whole file when shorter).
std::string ReadHeaderText(ByteSource* src, const std::string& file) {
  std::string text;
  std::array<std::uint8_t, 4096> buf{};
  while (text.size() < kMaxHeaderBytes) {
    const std::size_t k = src->Read(buf.data(), buf.size());
    if (k == 0) return text;
    const std::size_t from = text.size() < 2 ? 0 : text.size() - 2;
    text.append(reinterpret_cast<const char*>(buf.data()), k);
    if (!text.starts_with("NRRD")) return text;  // the parser names the bad magic
    if (text.find("\n\n", from) != std::string::npos ||
        text.find("\n\r\n", from) != std::string::npos) {
      return text;
    }
  }
  throw VolumeFileError(file, "header", "no blank line ends the header within its first 1 MiB");
}

void CheckVolumeHeader(const NrrdHeader& h, const std::string& file) {
  if (h.dimension != 3) {
    FailField(file, "dimension",
              "expected 3 for a volume, got " + std::to_string(h.dimension) +
                  " (2-D files are height maps: ReadHeightMapNrrd)");
  }
}

VoxelType VoxelTypeOf(NrrdType t) {
  switch (t) {
    case NrrdType::kUInt8:
      return VoxelType::kUInt8;
    case NrrdType::kUInt16:
      return VoxelType::kUInt16;
    case NrrdType::kFloat32:
    case NrrdType::kFloat64:
      return VoxelType::kFloat32;
  }
  return VoxelType::kUInt8;
}

Volume MakeVolume(const NrrdHeader& h, const std::string& file) {
  Eigen::Matrix3d d;
  for (int a = 0; a < 3; ++a) d.col(a) = h.directions[a];
  try {
    return Volume(VoxelTypeOf(h.type), {h.sizes[0], h.sizes[1], h.sizes[2]}, h.origin, d);
  } catch (const std::invalid_argument& e) {
    throw VolumeFileError(file, "field 'space directions'", e.what());
  }
}

// Reads the samples of a located volume.
Volume ReadVolumeData(const NrrdHeader& h, ByteSource* src, const std::string& file) {
  LocateData(h, src, file);
  Volume v = MakeVolume(h, file);
  if (h.type == NrrdType::kFloat64) {
    std::vector<float> f;
    ReadFloatSamples(h, src, &f, file);
    std::copy(f.begin(), f.end(), v.voxels<float>().begin());
  } else {
    ReadSampleBytes(h, src, v.mutable_bytes(), file);
  }
  return v;
}

HeightMap ReadHeightMapData(const NrrdHeader& h, ByteSource* src, const std::string& file) {
  if (h.dimension != 2) {
    FailField(file, "dimension", "expected 2 for a height map, got " + std::to_string(h.dimension));
  }
  if (h.type != NrrdType::kFloat32 && h.type != NrrdType::kFloat64) {
    FailField(file, "type", "a height map holds float or double samples");
  }
  if (Lower(h.sample_units) != "mm") {
    FailField(file, "sample units",
              h.sample_units.empty() ? "missing; height map values need \"mm\""
                                     : "expected \"mm\", got " + Quote(h.sample_units));
  }
  LocateData(h, src, file);
  HeightMap map;
  map.sizes = {h.sizes[0], h.sizes[1]};
  map.origin = h.origin;
  map.directions.col(0) = h.directions[0];
  map.directions.col(1) = h.directions[1];
  ReadFloatSamples(h, src, &map.values, file);
  for (float& x : map.values) x = static_cast<float>(static_cast<double>(x) * kMmToM);
  return map;
}

// Opens the file holding the samples: the header's own file, positioned after the header,
// or its detached data file (relative to the header's folder).
std::unique_ptr<ByteSource> OpenData(const NrrdHeader& h, const std::filesystem::path& header_path,
                                     std::unique_ptr<FileSource> header_file,
                                     const std::string& label) {
  if (h.data_file.empty()) {
    header_file->Seek(h.data_offset);
    return header_file;
  }
  std::filesystem::path data = h.data_file;
  if (data.is_relative()) data = header_path.parent_path() / data;
  return std::make_unique<FileSource>(data, label, FieldWhere("data file"));
}

template <typename Result, typename Reader>
Result ReadFile(const std::filesystem::path& path, Reader read) {
  const std::string label = path.string();
  auto file = std::make_unique<FileSource>(path, label, "file");
  const std::string text = ReadHeaderText(file.get(), label);
  const NrrdHeader h = ParseNrrdHeader(text, label);
  const auto src = OpenData(h, path, std::move(file), label);
  return read(h, src.get(), label);
}

template <typename Result, typename Reader>
Result ReadMemory(std::string_view bytes, const std::string& label, Reader read) {
  const NrrdHeader h = ParseNrrdHeader(bytes, label);
  if (!h.data_file.empty()) {
    FailField(label, "data file",
              "a NRRD read from memory must hold its own data; read detached headers from files");
  }
  MemorySource src(bytes);
  src.Seek(h.data_offset);
  return read(h, &src, label);
}

// A file written under a temporary name in the same folder and renamed into place by Commit().
class AtomicFile {
 public:
  explicit AtomicFile(std::filesystem::path path) : path_(std::move(path)) {
    static std::atomic<unsigned> counter{0};
    temp_ = path_;
    temp_ += ".tmp-" + std::to_string(::getpid()) + "-" + std::to_string(counter++);
    file_.reset(std::fopen(temp_.c_str(), "wb"));
    if (!file_) Fail("cannot create");
  }
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;
  ~AtomicFile() {
    if (file_) {
      file_.reset();
      std::error_code ec;
      std::filesystem::remove(temp_, ec);
    }
  }
  void Write(const void* data, std::size_t n) {
    if (n > 0 && std::fwrite(data, 1, n, file_.get()) != n) Fail("cannot write");
  }
  void Write(std::string_view s) { Write(s.data(), s.size()); }
  // Flushes to disk and renames the file into place.
  void Commit() {
    if (std::fflush(file_.get()) != 0 || ::fsync(::fileno(file_.get())) != 0) Fail("cannot write");
    std::FILE* f = file_.release();
    if (std::fclose(f) != 0) {
      std::error_code ec;
      std::filesystem::remove(temp_, ec);
      Fail("cannot write");
    }
    std::error_code ec;
    std::filesystem::rename(temp_, path_, ec);
    if (ec) {
      std::filesystem::remove(temp_, ec);
      throw VolumeFileError(path_.string(), "file", "cannot rename the written file into place");
    }
  }

 private:
  [[noreturn]] void Fail(const std::string& what) const {
    throw VolumeFileError(path_.string(), "file",
                          what + " " + Quote(temp_.string()) + ": " + std::strerror(errno));
  }
  std::filesystem::path path_;
  std::filesystem::path temp_;
  FilePtr file_;
};

struct DeflateEnder {
  void operator()(z_stream* z) const { deflateEnd(z); }
};

void WriteGzip(AtomicFile* out, const std::uint8_t* data, std::size_t n, int level,
               const std::string& label) {
  z_stream zs{};
  if (deflateInit2(&zs, level, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY) != Z_OK) {
    throw VolumeFileError(label, "data", "cannot start gzip compression");
  }
  const std::unique_ptr<z_stream, DeflateEnder> guard(&zs);
  std::vector<std::uint8_t> buf(std::size_t{1} << 18);
  std::size_t done = 0;
  int ret = Z_OK;
  do {
    if (zs.avail_in == 0 && done < n) {
      const std::size_t chunk = std::min<std::size_t>(n - done, std::size_t{1} << 24);
      zs.next_in = const_cast<std::uint8_t*>(data + done);
      zs.avail_in = static_cast<uInt>(chunk);
      done += chunk;
    }
    const int flush = done == n ? Z_FINISH : Z_NO_FLUSH;
    zs.next_out = buf.data();
    zs.avail_out = static_cast<uInt>(buf.size());
    ret = deflate(&zs, flush);
    if (ret == Z_STREAM_ERROR) throw VolumeFileError(label, "data", "gzip compression failed");
    out->Write(buf.data(), buf.size() - zs.avail_out);
  } while (ret != Z_STREAM_END);
}

struct Image {
  const char* type;
  std::vector<std::int64_t> sizes;
  std::vector<Eigen::Vector3d> directions;  // [m]
  Eigen::Vector3d origin;                   // [m]
  const std::uint8_t* bytes;
  std::size_t byte_count;
  bool height_map;
};

void CheckWriteOptions(const NrrdWriteOptions& options) {
  if (options.encoding == NrrdEncoding::kGzip &&
      (options.gzip_level < 0 || options.gzip_level > 9)) {
    throw std::invalid_argument("NRRD gzip level " + std::to_string(options.gzip_level) +
                                " is outside 0...9");
  }
}

void WriteImage(const Image& image, const std::filesystem::path& path,
                const NrrdWriteOptions& options) {
  const std::string label = path.string();
  const bool gzip = options.encoding == NrrdEncoding::kGzip;
  std::string h = "NRRD0004\n";
  h += image.height_map ? "# sclera height map: values and geometry in mm, in the OCT frame M\n"
                        : "# sclera OCT volume: geometry in mm, in the OCT frame M\n";
  h += std::string("type: ") + image.type + "\n";
  h += "dimension: " + std::to_string(image.sizes.size()) + "\n";
  // ITK (and so 3D Slicer) writes and reads 3-D images with "space: left-posterior-superior";
  // its reader takes "space dimension: 3" the same way (no conversion), but LPS is the form
  // every reader is tested on. M's axes are written as LPS's axes, unchanged. ITK refuses a
  // 2-D image in a 3-D space whatever it is called, so height maps use the neutral
  // "space dimension: 3".
  h += image.height_map ? "space dimension: 3\n" : "space: left-posterior-superior\n";
  h += "sizes:";
  for (const std::int64_t s : image.sizes) h += " " + std::to_string(s);
  h += "\nspace directions:";
  for (const Eigen::Vector3d& d : image.directions) h += " " + FormatVector(d * kMToMm);
  h += image.height_map ? "\nkinds: domain domain\n" : "\nkinds: domain domain domain\n";
  h += "endian: little\n";
  h += std::string("encoding: ") + (gzip ? "gzip" : "raw") + "\n";
  h += "space units: \"mm\" \"mm\" \"mm\"\n";
  h += "space origin: " + FormatVector(image.origin * kMToMm) + "\n";
  if (image.height_map) h += "sample units: mm\n";

  auto write_data = [&](AtomicFile* out) {
    if (gzip) {
      WriteGzip(out, image.bytes, image.byte_count, options.gzip_level, label);
    } else {
      out->Write(image.bytes, image.byte_count);
    }
  };
  if (options.detached) {
    std::filesystem::path data = path;
    data.replace_extension(gzip ? ".raw.gz" : ".raw");
    if (data == path) data += ".data";
    h += "data file: " + data.filename().string() + "\n";
    AtomicFile data_file(data);
    write_data(&data_file);
    data_file.Commit();
    AtomicFile header(path);
    header.Write(h);
    header.Commit();
  } else {
    h += "\n";
    AtomicFile file(path);
    file.Write(h);
    write_data(&file);
    file.Commit();
  }
}

}  // namespace

Volume ReadNrrd(const std::filesystem::path& file) {
  return ReadFile<Volume>(file, [](const NrrdHeader& h, ByteSource* src, const std::string& f) {
    CheckVolumeHeader(h, f);
    return ReadVolumeData(h, src, f);
  });
}

Volume ReadNrrdFromMemory(std::string_view bytes, const std::string& file_label) {
  return ReadMemory<Volume>(bytes, file_label,
                            [](const NrrdHeader& h, ByteSource* src, const std::string& f) {
                              CheckVolumeHeader(h, f);
                              return ReadVolumeData(h, src, f);
                            });
}

HeightMap ReadHeightMapNrrd(const std::filesystem::path& file) {
  return ReadFile<HeightMap>(file, ReadHeightMapData);
}

HeightMap ReadHeightMapNrrdFromMemory(std::string_view bytes, const std::string& file_label) {
  return ReadMemory<HeightMap>(bytes, file_label, ReadHeightMapData);
}

void WriteNrrd(const Volume& volume, const std::filesystem::path& file,
               const NrrdWriteOptions& options) {
  if (volume.voxel_count() <= 0) throw std::invalid_argument("cannot write an empty volume");
  CheckWriteOptions(options);
  Image image;
  image.type = volume.type() == VoxelType::kUInt8    ? "uint8"
               : volume.type() == VoxelType::kUInt16 ? "uint16"
                                                     : "float";
  image.sizes.assign(volume.sizes().begin(), volume.sizes().end());
  for (int a = 0; a < 3; ++a) image.directions.push_back(volume.directions().col(a));
  image.origin = volume.origin();
  image.bytes = volume.bytes();
  image.byte_count = volume.byte_count();
  image.height_map = false;
  WriteImage(image, file, options);
}

void WriteHeightMapNrrd(const HeightMap& map, const std::filesystem::path& file,
                        const NrrdWriteOptions& options) {
  CheckWriteOptions(options);
  if (map.sizes[0] <= 0 || map.sizes[1] <= 0) {
    throw std::invalid_argument("cannot write a height map of size " +
                                std::to_string(map.sizes[0]) + " x " +
                                std::to_string(map.sizes[1]));
  }
  if (static_cast<std::uint64_t>(map.values.size()) !=
      static_cast<std::uint64_t>(map.sizes[0]) * static_cast<std::uint64_t>(map.sizes[1])) {
    throw std::invalid_argument("height map holds " + std::to_string(map.values.size()) +
                                " values for " + std::to_string(map.sizes[0]) + " x " +
                                std::to_string(map.sizes[1]) + " samples");
  }
  const Eigen::Vector3d d0 = map.directions.col(0), d1 = map.directions.col(1);
  if (!map.directions.allFinite() || !map.origin.allFinite() ||
      !(d0.cross(d1).norm() >= 1e-9 * d0.norm() * d1.norm()) || d0.norm() == 0.0 ||
      d1.norm() == 0.0) {
    throw std::invalid_argument(
        "height map directions are not two finite non-parallel vectors, or its origin is not "
        "finite");
  }
  std::vector<float> mm(map.values.size());
  std::transform(map.values.begin(), map.values.end(), mm.begin(),
                 [](float x) { return static_cast<float>(static_cast<double>(x) * kMToMm); });
  Image image;
  image.type = "float";
  image.sizes = {map.sizes[0], map.sizes[1]};
  image.directions = {d0, d1};
  image.origin = map.origin;
  image.bytes = reinterpret_cast<const std::uint8_t*>(mm.data());
  image.byte_count = mm.size() * sizeof(float);
  image.height_map = true;
  WriteImage(image, file, options);
}

}  // namespace sclera
