// nmpcm-rig: HIL sessions, recordings, reports. See docs/rig.md.
#include <malloc.h>

#include <iostream>
#include <string>
#include <vector>

#include "nmpcm/cli/cli.hpp"

int main(int argc, char** argv) {
  // A run is a short process that allocates a few MB (MuJoCo's model and data, the log, the
  // report) and frees much of it again: keep freed memory in the heap for reuse rather than
  // unmapping it (glibc trims the heap's top past 128 kB and serves blocks past 128 kB-32 MB by
  // mmap, both by default), so that fewer pages are faulted in twice: 657 -> 625 minor page
  // faults of a 2 s hover run with its log check. The runs of a campaign, forked from this
  // process, inherit the setting.
  mallopt(M_MMAP_THRESHOLD, 64 << 20);
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
  std::vector<std::string> args(argv + 1, argv + argc);
  return nmpcm::cli::run_cli(args, std::cout, std::cerr);
}
