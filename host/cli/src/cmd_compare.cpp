// `nmpcm-rig compare`: one scenario with every controller, the comparison table.
#include <CLI/CLI.hpp>

#include <filesystem>
#include <fstream>
#include <ostream>

#include "cli_output.hpp"
#include "commands.hpp"
#include "nmpcm/rig/host_controller.hpp"
#include "nmpcm/rig/report.hpp"
#include "nmpcm/rig/session.hpp"

namespace nmpcm::cli {

namespace {

class CompareCommand final : public Command {
 public:
  explicit CompareCommand(CLI::App& app);
  int run(std::ostream& out, std::ostream& err) override;

 private:
  // The command line that reproduces the table (its header).
  std::string command_line() const;
  void write_table(const std::vector<nlohmann::json>& reports) const;

  std::string scenario_ = "paper-step", out_, results_, delay_ = "zero";
  std::vector<std::string> controllers_;
  CLI::Option* seed_opt_ = nullptr;
  uint64_t seed_ = 0;
  bool quiet_ = false;
};

CompareCommand::CompareCommand(CLI::App& app) {
  sub = app.add_subcommand(
      "compare",
      "Run one scenario with every controller and write the comparison table (docs/results.md)");
  sub->add_option("--scenario", scenario_, "Scenario name or path")->capture_default_str();
  sub->add_option("--controllers", controllers_,
                  "Controllers to run (default: pid nmpc-pid nmpc-full, and nmpc-ipopt when built)")
      ->check(CLI::IsMember(controller_names()));
  sub->add_option("--out", out_,
                  "Folder for the runs, one subfolder per controller (default: runs/compare-...)");
  sub->add_option("--results", results_, "Where to write the table (default: OUT/results.md)");
  sub->add_option("--delay", delay_, "zero | measured | fixed:US")->capture_default_str();
  seed_opt_ = sub->add_option("--seed", seed_, "Run seed (default: the scenario's)");
  sub->add_flag("-q,--quiet", quiet_, "No progress lines");
}

std::string CompareCommand::command_line() const {
  std::string command = "nmpcm-rig compare --scenario " + scenario_ + " --delay " + delay_;
  if (*seed_opt_) command += " --seed " + std::to_string(seed_);
  command += " --controllers";
  for (const auto& c : controllers_) command += " " + c;
  return command;
}

void CompareCommand::write_table(const std::vector<nlohmann::json>& reports) const {
  const auto parent = std::filesystem::path(results_).parent_path();
  if (!parent.empty()) std::filesystem::create_directories(parent);
  std::ofstream f(results_);
  if (!f) throw std::runtime_error("cannot write " + results_);
  f << rig::comparison_markdown(reports, command_line());
  if (!f) throw std::runtime_error("cannot write " + results_);
}

int CompareCommand::run(std::ostream& out, std::ostream& err) {
  if (controllers_.empty()) {
    controllers_ = {"pid", "nmpc-pid", "nmpc-full"};
    if (rig::have_ipopt_controller()) controllers_.push_back("nmpc-ipopt");
  }
  if (out_.empty()) out_ = rig::fresh_run_dir("runs", "compare-" + scenario_, "all", seed_);
  if (results_.empty()) results_ = out_ + "/results.md";
  std::vector<nlohmann::json> reports;
  for (const auto& c : controllers_) {
    ProgressPrinter progress(err);
    try {
      rig::SessionOptions o;
      o.scenario = scenario_;
      o.controller = rig::ControllerChoice::parse(c);
      o.delay = rig::DelayPolicy::parse(delay_);
      if (*seed_opt_) o.seed = seed_;
      o.out_dir = out_ + "/" + c;
      o.command_timeout = std::chrono::milliseconds(10000);
      if (!quiet_) {
        o.on_progress = [&](const rig::Progress& p) { progress(p); };
        err << "nmpcm-rig compare: " << scenario_ << " / " << c << "\n";
      }
      const rig::SessionResult r = rig::run_session(o);
      progress.finish();
      print_summary(out, r);
      reports.push_back(r.report);
    } catch (const std::exception& e) {
      progress.finish();
      err << "nmpcm-rig compare: error: " << c << ": " << e.what() << "\n";
      return 1;
    }
  }
  try {
    write_table(reports);
  } catch (const std::exception& e) {
    err << "nmpcm-rig compare: error: " << e.what() << "\n";
    return 1;
  }
  out << "comparison table: " << results_ << " (runs in " << out_ << ")\n";
  return 0;
}

}  // namespace

std::unique_ptr<Command> add_compare_command(CLI::App& app) {
  return std::make_unique<CompareCommand>(app);
}

}  // namespace nmpcm::cli
