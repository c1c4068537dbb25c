// `nmpcm-rig campaign SPEC.json --out DIR ...` and `nmpcm-rig campaign collect DIR`: many runs
// from a spec (host/campaign, docs/campaigns.md). The campaign parses its own options, so this
// subcommand passes everything after `campaign` through unparsed.
#include <CLI/CLI.hpp>

#include <iostream>
#include <memory>
#include <ostream>
#include <string>
#include <vector>

#include "commands.hpp"
#include "nmpcm/campaign/cli.hpp"
#include "nmpcm/campaign/runner.hpp"
#include "nmpcm/cli/cli.hpp"
#include "nmpcm/sim/quad_plant.hpp"

namespace nmpcm::cli {

namespace {

// The command line the forked runs parse, built once before the first fork.
std::unique_ptr<PreparedCli> g_runs_cli;

class CampaignCommand final : public Command {
 public:
  explicit CampaignCommand(CLI::App& app) {
    sub = app.add_subcommand(
        "campaign",
        "Sweep the flight envelope: many runs from a spec, in parallel or as a Slurm job "
        "array, judged by pass criteria and gates (`campaign --help`, docs/campaigns.md)");
    sub->set_help_flag();  // --help goes to the campaign's own parser
    sub->allow_extras();
    sub->prefix_command();
  }

  int run(std::ostream& out, std::ostream& err) override {
    std::vector<std::string> args = sub->remaining();
    args.insert(args.begin(), "campaign");
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    // The runs fork from this process and call the rig's entry point (no exec per run), and
    // copy the MuJoCo model compiled here once instead of each parsing and compiling its XML.
    sim::preload_model();
    g_runs_cli = std::make_unique<PreparedCli>();
    campaign::set_in_process_rig([](const std::vector<std::string>& run_args) {
      return g_runs_cli->run(run_args, std::cout, std::cerr);
    });
    return campaign::run_campaign_cli(static_cast<int>(args.size()), argv.data(), out, err);
  }
};

}  // namespace

std::unique_ptr<Command> add_campaign_command(CLI::App& app) {
  return std::make_unique<CampaignCommand>(app);
}

}  // namespace nmpcm::cli
