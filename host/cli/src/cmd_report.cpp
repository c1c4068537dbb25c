// `nmpcm-rig report RUN...`: PNG plots, report.md and report.html of one or more runs.
#include <CLI/CLI.hpp>

#include <filesystem>
#include <ostream>

#include "commands.hpp"
#include "nmpcm/rig/report.hpp"
#include "nmpcm/rig/session.hpp"

namespace nmpcm::cli {

namespace {

class ReportCommand final : public Command {
 public:
  explicit ReportCommand(CLI::App& app) {
    sub = app.add_subcommand(
        "report",
        "PNG plots, report.md and a self-contained report.html of one or more runs (overlaid)");
    sub->add_option("runs", runs_, "Run folders (or their run.lcm)")->required();
    sub->add_option(
        "--out", out_,
        "Output folder (default: the run's folder/report for one run, else runs/report-...)");
  }

  int run(std::ostream& out, std::ostream& err) override {
    try {
      if (out_.empty()) {
        out_ = runs_.size() == 1 && std::filesystem::is_directory(runs_[0])
                   ? runs_[0] + "/report"
                   : rig::fresh_run_dir("runs", "report", "overlay", 0);
      }
      const std::vector<std::string> files = rig::make_report(runs_, out_);
      out << "report of " << runs_.size() << " run(s) in " << out_ << ":\n";
      for (const auto& f : files) out << "  " << f << "\n";
      return 0;
    } catch (const std::exception& e) {
      err << "nmpcm-rig report: error: " << e.what() << "\n";
      return 1;
    }
  }

 private:
  std::vector<std::string> runs_;
  std::string out_;
};

}  // namespace

std::unique_ptr<Command> add_report_command(CLI::App& app) {
  return std::make_unique<ReportCommand>(app);
}

}  // namespace nmpcm::cli
