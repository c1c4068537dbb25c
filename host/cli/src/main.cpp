// nmpcm-rig: HIL sessions, recordings, reports. See docs/rig.md.
#include <malloc.h>
#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <iostream>
#include <string>
#include <vector>

#include "nmpcm/cli/cli.hpp"

namespace {

// The marker of the one re-exec below (so that it happens once, and LD_BIND_NOW is dropped again).
constexpr const char* kBindNowMarker = "NMPCM_RIG_BOUND_NOW";

// A campaign forks every run from this process, and a forked run binds each library function it
// calls first (the dynamic linker's lazy binding: a symbol lookup and a write into the GOT, a
// copy-on-write page of its own) anew, since the campaign itself never called them. So
// `campaign` re-executes itself once with LD_BIND_NOW=1: the dynamic linker resolves every
// symbol at the start (about 1 ms, once), the runs inherit the bound GOTs read-only (RELRO), and
// LD_BIND_NOW is unset again so that nothing the runs start (a pty firmware, QEMU) inherits it.
// A 2 s hover run of sim/campaigns/throughput-200.json: 17.5 -> 15.2 ms CPU, 401 -> 355 minor
// page faults, 12.4 -> 10.6 MB max RSS (docs/campaigns.md "Throughput").
void bind_now_for_campaign(int argc, char** argv) {
  if (std::getenv(kBindNowMarker)) {
    unsetenv(kBindNowMarker);
    unsetenv("LD_BIND_NOW");
    return;
  }
  if (argc < 2 || std::strcmp(argv[1], "campaign") != 0 || std::getenv("LD_BIND_NOW")) return;
  setenv(kBindNowMarker, "1", 1);
  setenv("LD_BIND_NOW", "1", 1);
  execv("/proc/self/exe", argv);
  unsetenv(kBindNowMarker);  // no re-exec (no /proc): go on lazily bound
  unsetenv("LD_BIND_NOW");
}

}  // namespace

int main(int argc, char** argv) {
  bind_now_for_campaign(argc, argv);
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
