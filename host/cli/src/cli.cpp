// run_cli: the nmpcm-rig application (CLI11) and its subcommands, one file each
// (commands.hpp); this file only declares them in order, parses and dispatches.
#include "nmpcm/cli/cli.hpp"

#include <CLI/CLI.hpp>

#include <memory>
#include <ostream>

#include "commands.hpp"

namespace nmpcm::cli {

int run_cli(const std::vector<std::string>& args_in, std::ostream& out, std::ostream& err) {
  CLI::App app{
      "nmpcm-rig: hardware-in-the-loop rig of the NMPCM quadrotor controller.\n"
      "Closes the loop between a MuJoCo quadrotor and the firmware (in-process, pty, QEMU or USB "
      "serial),\n"
      "records everything in an LCM log and reports tracking and timing figures. See docs/rig.md.",
      "nmpcm-rig"};
  app.require_subcommand(1);
  app.failure_message(CLI::FailureMessage::simple);

  std::unique_ptr<Command> commands[] = {
      add_run_command(app),
      add_check_command(app),
      add_failsafe_latency_command(app),
      add_list_scenarios_command(app),
      add_export_command(app),
      add_replay_command(app),
      add_report_command(app),
      add_compare_command(app),
      add_render_command(app),
      add_wakeup_command(app),
      add_campaign_command(app),
  };

  std::vector<std::string> args(args_in.rbegin(),
                                args_in.rend());  // CLI11 parses a reversed vector
  try {
    app.parse(args);
  } catch (const CLI::ParseError& e) {
    return app.exit(e, out, err) == 0 ? 0 : 2;
  }
  for (const auto& c : commands) {
    if (*c->sub) return c->run(out, err);
  }
  return 2;
}

}  // namespace nmpcm::cli
