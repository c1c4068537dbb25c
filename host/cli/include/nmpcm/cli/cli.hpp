// The nmpcm-rig command line as a function, so tests run it in-process.
#pragma once

#include <iosfwd>
#include <memory>
#include <string>
#include <vector>

namespace nmpcm::cli {

// Runs `nmpcm-rig args...` (args without the program name). Results go to out,
// progress and errors to err. Returns the process exit status: 0 ok, 1 the
// command failed (session error, unreadable log), 2 bad usage.
int run_cli(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);

// The same command line, built (every subcommand and option: about a tenth of a short run's CPU
// time) apart from its one parse: a campaign builds it once before it forks its runs, and each
// run only parses and runs.
class PreparedCli {
 public:
  PreparedCli();
  ~PreparedCli();
  PreparedCli(const PreparedCli&) = delete;
  PreparedCli& operator=(const PreparedCli&) = delete;
  // As run_cli; once per object (CLI11 keeps what it parsed).
  int run(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace nmpcm::cli
