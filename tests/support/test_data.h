#pragma once

#include <filesystem>
#include <string>

namespace sclera::test {

/// The repository's data folder (robot files, eyes, tasks).
[[nodiscard]] std::filesystem::path DataDir();
/// The robot file data/robots/iriss2.yaml.
[[nodiscard]] std::filesystem::path Iriss2RobotFile();
/// A fresh empty temporary folder for one test, removed by the OS's tmp cleaning.
[[nodiscard]] std::filesystem::path TempDir(const std::string& name);

}  // namespace sclera::test
