#include "tests/support/test_data.h"

#include <unistd.h>

#include <fstream>
#include <sstream>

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

std::vector<std::vector<double>> ReadCsv(const std::filesystem::path& file, std::string* header) {
  std::ifstream in(file);
  std::getline(in, *header);
  std::vector<std::vector<double>> rows;
  std::string line;
  while (std::getline(in, line)) {
    std::vector<double> row;
    std::stringstream cells(line);
    std::string cell;
    while (std::getline(cells, cell, ',')) row.push_back(std::stod(cell));
    rows.push_back(std::move(row));
  }
  return rows;
}

}  // namespace sclera::test
