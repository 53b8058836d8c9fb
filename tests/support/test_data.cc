#include "tests/support/test_data.h"

#include <unistd.h>

namespace sclera::test {

std::filesystem::path DataDir() { return SCLERA_DATA_DIR; }

std::filesystem::path Iriss2RobotFile() { return DataDir() / "robots" / "iriss2.yaml"; }

std::filesystem::path TempDir(const std::string& name) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() /
                                    ("sclera_test_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

}  // namespace sclera::test
