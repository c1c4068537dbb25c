// `nmpcm-rig export LOG`: one CSV file per channel of a run log.
#include <CLI/CLI.hpp>

#include <filesystem>
#include <ostream>

#include "cli_output.hpp"
#include "commands.hpp"
#include "nmpcm/rig/recorder.hpp"
#include "nmpcm/rig/report.hpp"

namespace nmpcm::cli {

namespace {

class ExportCommand final : public Command {
 public:
  explicit ExportCommand(CLI::App& app) {
    sub = app.add_subcommand("export", "Export a run log to one CSV file per channel");
    sub->add_option("log", log_, "The run's log (OUT/run.lcm) or its folder")->required();
    sub->add_flag("--csv", csv_,
                  "CSV per channel (the only format; the flag is accepted for clarity)");
    sub->add_option("--out", out_, "Folder for the CSV files (default: <log folder>/csv)");
  }

  int run(std::ostream& out, std::ostream& err) override {
    try {
      const std::string log = log_path_of(log_);
      std::string dir = out_;
      if (dir.empty()) {
        const auto parent = std::filesystem::path(log).parent_path();
        dir = (parent.empty() ? std::filesystem::path(".") : parent).string() + "/csv";
      }
      const rig::RunLog rl = rig::read_log(log);
      const auto files = rig::export_csv(rl, dir);
      out << "exported " << rl.events << " events of " << log << " to " << dir << ":\n";
      for (const auto& f : files) out << "  " << f << "\n";
      return 0;
    } catch (const std::exception& e) {
      err << "nmpcm-rig export: error: " << e.what() << "\n";
      return 1;
    }
  }

 private:
  std::string log_;
  std::string out_;
  bool csv_ = true;
};

}  // namespace

std::unique_ptr<Command> add_export_command(CLI::App& app) {
  return std::make_unique<ExportCommand>(app);
}

}  // namespace nmpcm::cli
