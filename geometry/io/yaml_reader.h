#pragma once

#include <filesystem>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include <yaml-cpp/yaml.h>

#include "geometry/io/units.h"

namespace sclera {

/// A file that does not follow its schema. what() lists every problem found, one per line,
/// each as "file:line:column: field: problem".
class SchemaError : public std::runtime_error {
 public:
  SchemaError(const std::string& message, std::vector<std::string> problems)
      : std::runtime_error(message), problems_(std::move(problems)) {}
  /// The problems, one entry each, in file order.
  [[nodiscard]] const std::vector<std::string>& problems() const { return problems_; }

 private:
  std::vector<std::string> problems_;
};

namespace internal {
struct YamlErrorSink {
  std::string file;
  std::vector<std::string> problems;
};
}  // namespace internal

/// One node of a YAML document being read against a strict schema, with its dotted path
/// ("joints[2].max_speed") and its position in the file. Accessors record a problem and
/// return a neutral value instead of throwing, so that one pass reports every error;
/// YamlReader::ThrowIfErrors() then throws them all at once.
class YamlField {
 public:
  YamlField(YAML::Node node, std::string path, std::shared_ptr<internal::YamlErrorSink> sink,
            bool present = true)
      : node_(std::move(node)), path_(std::move(path)), sink_(std::move(sink)), present_(present) {}

  [[nodiscard]] const std::string& path() const { return path_; }
  [[nodiscard]] const YAML::Node& node() const { return node_; }
  [[nodiscard]] bool IsMap() const { return present_ && node_.IsMap(); }
  /// False for a field that was asked for but is absent (already recorded as missing).
  [[nodiscard]] bool present() const { return present_; }

  /// Records a problem at this node ("file:line:col: path: message").
  void Fail(std::string_view message) const;

  /// Requires this node to be a map whose keys are all in `allowed`; records each unknown
  /// or duplicated key at its own line. Returns false when this node is not a map.
  bool ExpectMap(std::initializer_list<std::string_view> allowed) const;

  /// True when this node is a map holding `key`.
  [[nodiscard]] bool Has(std::string_view key) const;

  /// The child `key`; records "missing field" when absent (the returned field is null).
  [[nodiscard]] YamlField Child(std::string_view key) const;
  /// The elements of the sequence `key` (records a problem when absent or not a sequence).
  [[nodiscard]] std::vector<YamlField> Sequence(std::string_view key) const;
  /// This node's elements, when it is a sequence (records a problem otherwise).
  [[nodiscard]] std::vector<YamlField> Elements() const;

  /// Scalar child `key` as a quantity of `dimension`, in SI; NaN after a recorded problem.
  [[nodiscard]] double Quantity(std::string_view key, const Dimension& dimension) const;
  /// The same for an optional field: nullopt when absent.
  [[nodiscard]] std::optional<double> OptionalQuantity(std::string_view key,
                                                       const Dimension& dimension) const;
  /// This node as a quantity of `dimension`.
  [[nodiscard]] double AsQuantity(const Dimension& dimension) const;
  /// Sequence child `key` of exactly `n` quantities of `dimension`.
  [[nodiscard]] std::vector<double> QuantityList(std::string_view key, std::size_t n,
                                                 const Dimension& dimension) const;
  /// Scalar child `key` as a whole number in [min, max].
  [[nodiscard]] long long Integer(std::string_view key, long long min, long long max) const;
  /// Scalar child `key` as a string; when `allowed` is not empty it must be one of them.
  [[nodiscard]] std::string String(std::string_view key,
                                   std::initializer_list<std::string_view> allowed = {}) const;

 private:
  [[nodiscard]] std::string Where() const;
  [[nodiscard]] std::optional<std::string> ScalarText() const;

  YAML::Node node_;
  std::string path_;
  std::shared_ptr<internal::YamlErrorSink> sink_;
  bool present_ = true;
};

/// Reads a YAML file for strict-schema parsing. Syntax errors throw at once; schema problems
/// are collected by the YamlFields and thrown together by ThrowIfErrors().
class YamlReader {
 public:
  /// @throws SchemaError when the file cannot be read or is not valid YAML (with its line).
  explicit YamlReader(const std::filesystem::path& file);
  /// From YAML text; `file_label` names it in messages.
  /// @throws SchemaError when the text is not valid YAML.
  YamlReader(std::string_view text, std::string file_label);

  [[nodiscard]] YamlField root() const { return {root_, "", sink_}; }
  [[nodiscard]] const std::string& file() const { return sink_->file; }
  /// Throws a SchemaError listing every recorded problem, if any.
  void ThrowIfErrors() const;

 private:
  YAML::Node root_;
  std::shared_ptr<internal::YamlErrorSink> sink_;
};

}  // namespace sclera
