// `nmpcm-rig replay LOG`: recompute a run's report from its log (--report),
// re-drive a controller with its sensor frames (--redrive), or run it again (--rerun).
#include <CLI/CLI.hpp>

#include <filesystem>
#include <fstream>
#include <ostream>

#include "cli_output.hpp"
#include "commands.hpp"
#include "nmpcm/rig/recorder.hpp"
#include "nmpcm/rig/replay.hpp"
#include "nmpcm/rig/report.hpp"
#include "nmpcm/rig/session.hpp"

namespace nmpcm::cli {

namespace {

class ReplayCommand final : public Command {
 public:
  explicit ReplayCommand(CLI::App& app);
  int run(std::ostream& out, std::ostream& err) override;

 private:
  int report(const rig::RunLog& log, const std::string& log_path, std::ostream& out) const;
  int redrive(const rig::RunLog& log, std::ostream& out) const;
  int rerun(const rig::RunLog& log, const std::string& log_path, std::ostream& out,
            std::ostream& err) const;

  std::string log_, out_;
  rig::RedriveOptions redrive_;
  int timeout_ms_ = 2000;
  bool report_ = false, redrive_mode_ = false, rerun_ = false, quiet_ = false;
};

ReplayCommand::ReplayCommand(CLI::App& app) {
  redrive_.mcu = "emulated";
  redrive_.tolerance = 1e-4;
  sub = app.add_subcommand("replay",
                           "Learn from a recorded run: recompute its report, re-drive a "
                           "controller with its sensor frames, or run it again");
  CLI::App* rp = sub;
  rp->add_option("log", log_, "The run's log (OUT/run.lcm) or its folder")->required();
  rp->add_flag("--report", report_,
               "Recompute every figure from the log alone (default when no other mode is given); "
               "checked against the run's report.json when it is next to the log");
  rp->add_flag(
      "--redrive", redrive_mode_,
      "Feed the recorded sensor frames, open loop and in lockstep, to the controller on --mcu and "
      "compare each command with the recorded one; exit status 1 when a channel exceeds "
      "--tolerance");
  rp->add_flag("--rerun", rerun_,
               "Run the manifest's session again (same scenario, controller, seeds, parameters) "
               "and compare the "
               "new log with the old one event for event");
  rp->add_option("--mcu", redrive_.mcu, "--redrive: emulated | pty | qemu | serial:PATH")
      ->capture_default_str();
  rp->add_option("--tolerance", redrive_.tolerance,
                 "--redrive: per-channel absolute tolerance [rad/s, N, N m]")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  rp->add_option("--timeout-ms", timeout_ms_, "--redrive: wall time to wait for each answer")
      ->capture_default_str()
      ->check(CLI::Range(1, 600000));
  rp->add_flag("--virtual-cycles", redrive_.virtual_cycles,
               "--redrive on the emulated MCU: virtual cycle counter");
  rp->add_option("--out", out_,
                 "--report: write report.json/report.md here; --rerun: the new run's folder");
  rp->add_flag("-q,--quiet", quiet_, "--rerun: no progress line");
}

int ReplayCommand::report(const rig::RunLog& log, const std::string& log_path,
                          std::ostream& out) const {
  const nlohmann::json report = rig::compute_report(log);
  if (!out_.empty()) rig::write_report(out_, report);
  out << rig::report_markdown(report);
  const auto saved = std::filesystem::path(log_path).parent_path() / "report.json";
  if (!std::filesystem::exists(saved)) return 0;
  std::ifstream f(saved);
  const nlohmann::json old = nlohmann::json::parse(f, nullptr, false);
  if (old == report) {
    out << "\nreplay --report: every figure equals " << saved.string() << "\n";
    return 0;
  }
  out << "\nreplay --report: differs from " << saved.string() << ":\n";
  const nlohmann::json patch = nlohmann::json::diff(old, report);
  for (const auto& p : patch) out << "  " << p.dump() << "\n";
  return 1;
}

int ReplayCommand::redrive(const rig::RunLog& log, std::ostream& out) const {
  rig::RedriveOptions o = redrive_;
  o.command_timeout = std::chrono::milliseconds(timeout_ms_);
  const rig::RedriveResult r = rig::redrive(log, o);
  out << rig::redrive_text(r, o.tolerance);
  return r.pass ? 0 : 1;
}

int ReplayCommand::rerun(const rig::RunLog& log, const std::string& log_path, std::ostream& out,
                         std::ostream& err) const {
  const nlohmann::json man = nlohmann::json::parse(log.manifest.json);
  rig::SessionOptions o = rig::options_from_manifest(man);
  o.out_dir = out_;
  ProgressPrinter progress(err);
  if (!quiet_) o.on_progress = [&](const rig::Progress& p) { progress(p); };
  const rig::SessionResult r = rig::run_session(o);
  progress.finish();
  print_summary(out, r);
  const std::string diff = rig::compare_logs(log_path, r.log_path);
  if (diff.empty()) {
    out << "replay --rerun: the new log matches " << log_path << " event for event\n";
    return 0;
  }
  out << "replay --rerun: the new log differs from " << log_path << ": " << diff << "\n";
  if (o.virtual_cycles) return 1;
  out << "  (the run was recorded without --virtual-cycles: reported solve times come from the "
         "host "
         "clock and may differ)\n";
  return 0;
}

int ReplayCommand::run(std::ostream& out, std::ostream& err) {
  try {
    const std::string log_path = log_path_of(log_);
    const rig::RunLog log = rig::read_log(log_path);
    const std::string incompatible = rig::check_log_compatible(log);
    if (!incompatible.empty()) {
      err << "nmpcm-rig replay: refused: " << log_path << ": " << incompatible << "\n";
      return 1;
    }
    const bool report_mode = report_ || (!redrive_mode_ && !rerun_);
    int status = 0;
    if (report_mode && report(log, log_path, out) != 0) status = 1;
    if (redrive_mode_ && redrive(log, out) != 0) status = 1;
    if (rerun_ && rerun(log, log_path, out, err) != 0) status = 1;
    return status;
  } catch (const std::exception& e) {
    err << "nmpcm-rig replay: error: " << e.what() << "\n";
    return 1;
  }
}

}  // namespace

std::unique_ptr<Command> add_replay_command(CLI::App& app) {
  return std::make_unique<ReplayCommand>(app);
}

}  // namespace nmpcm::cli
