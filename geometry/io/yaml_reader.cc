#include "geometry/io/yaml_reader.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <set>
#include <sstream>

namespace sclera {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::string JoinPath(const std::string& parent, std::string_view key) {
  return parent.empty() ? std::string(key) : parent + "." + std::string(key);
}

std::string FormatMark(const std::string& file, const YAML::Mark& mark) {
  if (mark.is_null()) return file;
  return file + ":" + std::to_string(mark.line + 1) + ":" + std::to_string(mark.column + 1);
}

YAML::Node Parse(std::string_view text, const std::string& label) {
  try {
    return YAML::Load(std::string(text));
  } catch (const YAML::Exception& e) {
    const std::string problem = FormatMark(label, e.mark) + ": not valid YAML: " + e.msg;
    throw SchemaError(problem, {problem});
  }
}

}  // namespace

std::string YamlField::Where() const {
  // A null node made by Child() for a missing key carries no mark; its path still names it.
  return FormatMark(sink_->file, node_.Mark()) + ": " + (path_.empty() ? "(document)" : path_);
}

void YamlField::Fail(std::string_view message) const {
  sink_->problems.push_back(Where() + ": " + std::string(message));
}

bool YamlField::ExpectMap(std::initializer_list<std::string_view> allowed) const {
  if (!present_) return false;
  if (!node_.IsMap()) {
    Fail("expected a map of fields");
    return false;
  }
  std::set<std::string> seen;
  for (const auto& entry : node_) {
    const std::string key = entry.first.as<std::string>("");
    const YamlField key_field(entry.first, JoinPath(path_, key), sink_);
    if (std::find(allowed.begin(), allowed.end(), key) == allowed.end()) {
      std::string expected;
      for (const std::string_view a : allowed)
        expected += (expected.empty() ? "" : ", ") + std::string(a);
      key_field.Fail("unknown field (expected one of: " + expected + ")");
    } else if (!seen.insert(key).second) {
      key_field.Fail("field given twice");
    }
  }
  return true;
}

bool YamlField::Has(std::string_view key) const {
  return IsMap() && node_[std::string(key)].IsDefined();
}

YamlField YamlField::Child(std::string_view key) const {
  const std::string child_path = JoinPath(path_, key);
  if (!IsMap()) return {YAML::Node(), child_path, sink_, false};
  YAML::Node child = node_[std::string(key)];
  if (!child.IsDefined()) {
    sink_->problems.push_back(FormatMark(sink_->file, node_.Mark()) + ": " + child_path +
                              ": missing field");
    return {YAML::Node(), child_path, sink_, false};
  }
  return {child, child_path, sink_};
}

std::vector<YamlField> YamlField::Elements() const {
  std::vector<YamlField> out;
  if (!present_) return out;
  if (!node_.IsSequence()) {
    Fail("expected a list");
    return out;
  }
  for (std::size_t i = 0; i < node_.size(); ++i) {
    out.emplace_back(node_[i], path_ + "[" + std::to_string(i) + "]", sink_);
  }
  return out;
}

std::vector<YamlField> YamlField::Sequence(std::string_view key) const {
  if (!IsMap()) return {};
  return Child(key).Elements();
}

std::optional<std::string> YamlField::ScalarText() const {
  if (!present_) return std::nullopt;  // already recorded as missing
  if (!node_.IsScalar()) {
    Fail("expected a single value");
    return std::nullopt;
  }
  return node_.Scalar();
}

double YamlField::AsQuantity(const Dimension& dimension) const {
  const auto text = ScalarText();
  if (!text) return kNaN;
  try {
    return ParseQuantityAs(*text, dimension);
  } catch (const std::invalid_argument& e) {
    Fail(e.what());
    return kNaN;
  }
}

double YamlField::Quantity(std::string_view key, const Dimension& dimension) const {
  if (!IsMap()) return kNaN;
  return Child(key).AsQuantity(dimension);
}

std::optional<double> YamlField::OptionalQuantity(std::string_view key,
                                                  const Dimension& dimension) const {
  if (!Has(key)) return std::nullopt;
  return Quantity(key, dimension);
}

std::vector<double> YamlField::QuantityList(std::string_view key, std::size_t n,
                                            const Dimension& dimension) const {
  std::vector<double> out(n, kNaN);
  if (!IsMap()) return out;
  const YamlField list = Child(key);
  if (!list.present_) return out;
  const std::vector<YamlField> elements = list.Elements();
  if (!list.node_.IsSequence()) return out;
  if (elements.size() != n) {
    list.Fail("expected a list of " + std::to_string(n) + " values, got " +
              std::to_string(elements.size()));
    return out;
  }
  for (std::size_t i = 0; i < n; ++i) out[i] = elements[i].AsQuantity(dimension);
  return out;
}

long long YamlField::Integer(std::string_view key, long long min, long long max) const {
  if (!IsMap()) return 0;
  const YamlField field = Child(key);
  const auto text = field.ScalarText();
  if (!text) return 0;
  long long value = 0;
  std::istringstream in(*text);
  if (!(in >> value) || !in.eof()) {
    field.Fail("'" + *text + "' is not a whole number");
    return 0;
  }
  if (value < min || value > max) {
    field.Fail("'" + *text + "' out of range [" + std::to_string(min) + ", " + std::to_string(max) +
               "]");
    return 0;
  }
  return value;
}

std::string YamlField::String(std::string_view key,
                              std::initializer_list<std::string_view> allowed) const {
  if (!IsMap()) return {};
  const YamlField field = Child(key);
  const auto text = field.ScalarText();
  if (!text) return {};
  if (allowed.size() > 0 && std::find(allowed.begin(), allowed.end(), *text) == allowed.end()) {
    std::string expected;
    for (const std::string_view a : allowed)
      expected += (expected.empty() ? "" : ", ") + std::string(a);
    field.Fail("'" + *text + "' is not one of: " + expected);
    return {};
  }
  return *text;
}

YamlReader::YamlReader(const std::filesystem::path& file)
    : sink_(std::make_shared<internal::YamlErrorSink>()) {
  sink_->file = file.string();
  std::ifstream in(file, std::ios::binary);
  if (!in) {
    const std::string problem = sink_->file + ": cannot open file";
    throw SchemaError(problem, {problem});
  }
  std::ostringstream text;
  text << in.rdbuf();
  root_ = Parse(text.str(), sink_->file);
}

YamlReader::YamlReader(std::string_view text, std::string file_label)
    : sink_(std::make_shared<internal::YamlErrorSink>()) {
  sink_->file = std::move(file_label);
  root_ = Parse(text, sink_->file);
}

void YamlReader::ThrowIfErrors() const {
  if (sink_->problems.empty()) return;
  std::string message;
  for (const std::string& p : sink_->problems) message += (message.empty() ? "" : "\n") + p;
  throw SchemaError(message, sink_->problems);
}

}  // namespace sclera
