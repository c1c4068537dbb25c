// `nmpcm-rig check LOG`: validates a run log (every event decodes, manifest first,
// the frame counters reconcile); --truncate keeps the good prefix of a damaged one.
#include <CLI/CLI.hpp>

#include <ostream>

#include "cli_output.hpp"
#include "commands.hpp"
#include "nmpcm/rig/log_check.hpp"

namespace nmpcm::cli {

namespace {

class CheckCommand final : public Command {
 public:
  explicit CheckCommand(CLI::App& app) {
    sub = app.add_subcommand("check",
                             "Validate a run log: every event decodes, manifest first, the frame "
                             "counters reconcile; reports the first bad byte offset");
    sub->add_option("log", log_, "The run's log (OUT/run.lcm) or its folder")->required();
    sub->add_flag("--truncate", truncate_,
                  "Cut a damaged tail: keep the good prefix (the file is rewritten)");
  }

  int run(std::ostream& out, std::ostream& err) override {
    const std::string log = log_path_of(log_);
    const rig::LogCheckResult c = rig::check_log_file(log, truncate_);
    print_log_check(out, err, log, c);
    return c.ok ? 0 : 1;
  }

 private:
  std::string log_;
  bool truncate_ = false;
};

}  // namespace

std::unique_ptr<Command> add_check_command(CLI::App& app) {
  return std::make_unique<CheckCommand>(app);
}

}  // namespace nmpcm::cli
