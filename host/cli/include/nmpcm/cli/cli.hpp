// The nmpcm-rig command line as a function, so tests run it in-process.
#pragma once

#include <iosfwd>
#include <string>
#include <vector>

namespace nmpcm::cli {

// Runs `nmpcm-rig args...` (args without the program name). Results go to out,
// progress and errors to err. Returns the process exit status: 0 ok, 1 the
// command failed (session error, unreadable log), 2 bad usage.
int run_cli(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);

}  // namespace nmpcm::cli
