// What the session-running commands (run, replay --rerun, compare) print: the
// run summary and the progress line; and the log argument every log command takes.
#pragma once

#include <ostream>
#include <string>
#include <vector>

#include "nmpcm/rig/log_check.hpp"
#include "nmpcm/rig/session.hpp"

namespace nmpcm::cli {

// The run summary a user reads after `nmpcm-rig run`.
void print_summary(std::ostream& out, const rig::SessionResult& r);

// Progress on err: one line redrawn in place on a terminal, else a line every ~2 s.
class ProgressPrinter {
 public:
  // tty: err is std::cerr on a terminal.
  explicit ProgressPrinter(std::ostream& err);
  void operator()(const rig::Progress& p);
  // Ends the redrawn line.
  void finish();

 private:
  std::ostream& err_;
  bool tty_;
  bool drawn_ = false;
  double last_wall_ = -1e9;
};

// What `nmpcm-rig check LOG` prints for a checked log: the counts and notes on out, the
// problems on err, the verdict (OK, READABLE (incomplete), BAD) last on out.
void print_log_check(std::ostream& out, std::ostream& err, const std::string& log,
                     const rig::LogCheckResult& c);

// The check as JSON (run --check-log's OUT/check.json): ok, readable, events, good_bytes,
// file_bytes, bad_offset, has_end, problems, notes.
nlohmann::json log_check_json(const rig::LogCheckResult& c);

// A log argument: the run's run.lcm, or its folder (then FOLDER/run.lcm).
std::string log_path_of(const std::string& arg);

// The --controller names (CLI11 IsMember).
const std::vector<std::string>& controller_names();

}  // namespace nmpcm::cli
