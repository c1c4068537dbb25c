// The subcommands of nmpcm-rig, one file each (cmd_<name>.cpp). A command owns
// its options as typed fields that CLI11 fills while parsing; run() then turns
// what still is text into the rig's types once (rig::SessionOptions for run and
// compare) and runs. Exit status: 0 ok, 1 the command failed, 2 bad usage.
#pragma once

#include <iosfwd>
#include <memory>

namespace CLI {
class App;
}

namespace nmpcm::cli {

class Command {
 public:
  virtual ~Command() = default;
  // Runs the command after a successful parse.
  virtual int run(std::ostream& out, std::ostream& err) = 0;
  CLI::App* sub = nullptr;  // the subcommand on the app (true when given)
};

// Each adds its subcommand to app (in this order in --help) and returns it.
std::unique_ptr<Command> add_run_command(CLI::App& app);
std::unique_ptr<Command> add_check_command(CLI::App& app);
std::unique_ptr<Command> add_failsafe_latency_command(CLI::App& app);
std::unique_ptr<Command> add_list_scenarios_command(CLI::App& app);
std::unique_ptr<Command> add_export_command(CLI::App& app);
std::unique_ptr<Command> add_replay_command(CLI::App& app);
std::unique_ptr<Command> add_report_command(CLI::App& app);
std::unique_ptr<Command> add_compare_command(CLI::App& app);
std::unique_ptr<Command> add_render_command(CLI::App& app);
std::unique_ptr<Command> add_wakeup_command(CLI::App& app);
std::unique_ptr<Command> add_campaign_command(CLI::App& app);

}  // namespace nmpcm::cli
