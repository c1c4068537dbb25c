// run_cli: the nmpcm-rig application (CLI11) and its subcommands, one file each
// (commands.hpp); this file only declares them in order, parses and dispatches.
#include "nmpcm/cli/cli.hpp"

#include <CLI/CLI.hpp>

#include <memory>
#include <ostream>
#include <vector>

#include "commands.hpp"

namespace nmpcm::cli {

struct PreparedCli::Impl {
  CLI::App app{
      "nmpcm-rig: hardware-in-the-loop rig of the NMPCM quadrotor controller.\n"
      "Closes the loop between a MuJoCo quadrotor and the firmware (in-process, pty, QEMU or USB "
      "serial),\n"
      "records everything in an LCM log and reports tracking and timing figures. See docs/rig.md.",
      "nmpcm-rig"};
  std::vector<std::unique_ptr<Command>> commands;

  Impl() {
    app.require_subcommand(1);
    app.failure_message(CLI::FailureMessage::simple);
    commands.push_back(add_run_command(app));
    commands.push_back(add_check_command(app));
    commands.push_back(add_failsafe_latency_command(app));
    commands.push_back(add_list_scenarios_command(app));
    commands.push_back(add_export_command(app));
    commands.push_back(add_replay_command(app));
    commands.push_back(add_report_command(app));
    commands.push_back(add_compare_command(app));
    commands.push_back(add_render_command(app));
    commands.push_back(add_wakeup_command(app));
    commands.push_back(add_campaign_command(app));
  }
};

PreparedCli::PreparedCli() : impl_(std::make_unique<Impl>()) {}
PreparedCli::~PreparedCli() = default;

int PreparedCli::run(const std::vector<std::string>& args_in, std::ostream& out,
                     std::ostream& err) {
  std::vector<std::string> args(args_in.rbegin(),
                                args_in.rend());  // CLI11 parses a reversed vector
  try {
    impl_->app.parse(args);
  } catch (const CLI::ParseError& e) {
    return impl_->app.exit(e, out, err) == 0 ? 0 : 2;
  }
  for (const auto& c : impl_->commands) {
    if (*c->sub) return c->run(out, err);
  }
  return 2;
}

int run_cli(const std::vector<std::string>& args, std::ostream& out, std::ostream& err) {
  return PreparedCli().run(args, out, err);
}

}  // namespace nmpcm::cli
