// nmpcm-rig: HIL sessions, recordings, reports. See docs/rig.md.
#include <iostream>
#include <string>
#include <vector>

#include "nmpcm/cli/cli.hpp"

int main(int argc, char** argv) {
  std::vector<std::string> args(argv + 1, argv + argc);
  return nmpcm::cli::run_cli(args, std::cout, std::cerr);
}
