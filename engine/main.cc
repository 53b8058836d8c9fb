#include <iostream>
#include <string>
#include <vector>

#include "engine/cli/cli.h"

int main(int argc, char** argv) {
  const std::vector<std::string> args(argv + 1, argv + argc);
  return sclera::cli::RunCli(args, std::cout, std::cerr);
}
