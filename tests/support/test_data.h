#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace sclera::test {

/// The repository's data folder (robot files, eyes, tasks).
[[nodiscard]] std::filesystem::path DataDir();
/// The robot file data/robots/iriss2.yaml.
[[nodiscard]] std::filesystem::path Iriss2RobotFile();
/// A fresh empty temporary folder for one test, removed by the OS's tmp cleaning.
[[nodiscard]] std::filesystem::path TempDir(const std::string& name);
/// A CSV file of numbers (a trajectory, an export): its rows, its header line in `header`.
/// @throws std::invalid_argument (std::stod) for a cell that is not a number.
[[nodiscard]] std::vector<std::vector<double>> ReadCsv(const std::filesystem::path& file,
                                                       std::string* header);

}  // namespace sclera::test
