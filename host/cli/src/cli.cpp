#include "nmpcm/cli/cli.hpp"

#include <unistd.h>

#include <CLI/CLI.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <ostream>
#include <sstream>

#include "nmpcm/rig/recorder.hpp"
#include "nmpcm/rig/report.hpp"
#include "nmpcm/rig/session.hpp"
#include "nmpcm/sim/scenario.hpp"

namespace nmpcm::cli {

namespace {

std::string fmt(const nlohmann::json& v, const char* f) {
  if (v.is_null()) return "-";
  if (!v.is_number()) return v.dump();
  char b[64];
  std::snprintf(b, sizeof(b), f, v.get<double>());
  return b;
}

// The run summary a user reads after `nmpcm-rig run`.
void print_summary(std::ostream& out, const rig::SessionResult& r) {
  const auto& j = r.report;
  const auto& t = j["tracking"];
  const auto& s = j["timing"]["solve_us"];
  out << "scenario " << j["scenario"].get<std::string>() << ", controller " << j["controller"].get<std::string>()
      << ", mcu " << j["mcu"].get<std::string>() << ", " << j["mode"].get<std::string>() << ", seed "
      << j["seed"].dump() << ", delay " << j["delay"].get<std::string>() << "\n";
  out << "  simulated " << fmt(j["duration_s"], "%.2f") << " s in " << fmt(j["wall_s"], "%.2f") << " s wall ("
      << fmt(j["realtime_factor"], "%.1f") << "x real time), " << j["timing"]["ticks"].dump() << " ticks\n";
  out << "  tracking (position error norm, step " << fmt(t["step_size_m"], "%.3g") << " m): ISE "
      << fmt(t["ise"], "%.4g") << ", IAE " << fmt(t["iae"], "%.4g") << ", ITAE " << fmt(t["itae"], "%.4g")
      << ", ITSE " << fmt(t["itse"], "%.4g") << "\n";
  out << "  overshoot " << fmt(t["overshoot_pct"], "%.2f") << " %, rise time " << fmt(t["rise_time_s"], "%.3f")
      << " s, settling time (5 %) " << fmt(t["settling_time_s"], "%.3f") << " s, final error "
      << fmt(t["final_error_m"], "%.3g") << " m\n";
  out << "  U max " << fmt(t["u_max"][0], "%.3f") << " N, " << fmt(t["u_max"][1], "%.4f") << " / "
      << fmt(t["u_max"][2], "%.4f") << " / " << fmt(t["u_max"][3], "%.4f") << " N m; input-bound violations "
      << j["constraints"]["input_violations"].dump() << "\n";
  out << "  solve time p50 " << fmt(s["p50"], "%.0f") << " us, p99 " << fmt(s["p99"], "%.0f") << " us, max "
      << fmt(s["max"], "%.0f") << " us; QP iterations p50 " << fmt(j["timing"]["qp_iterations"]["p50"], "%.0f")
      << ", max " << fmt(j["timing"]["qp_iterations"]["max"], "%.0f") << "\n";
  const auto& l = j["link"];
  out << "  link: " << l["frames_sent"].dump() << " frames sent, " << l["frames_received"].dump() << " received, "
      << l["crc_errors"].dump() << " CRC errors, " << l["dropped"].dump() << " dropped, " << l["timeouts"].dump()
      << " timeouts\n";
  out << "report: " << r.out_dir << "/report.md (report.json, run.lcm, manifest.json)\n";
}

// Progress on err: one line redrawn in place on a terminal, else a line every ~2 s.
class ProgressPrinter {
 public:
  ProgressPrinter(std::ostream& err, bool tty) : err_(err), tty_(tty) {}
  void operator()(const rig::Progress& p) {
    if (!tty_) {
      if (p.wall_s - last_wall_ < 2.0) return;
      last_wall_ = p.wall_s;
    }
    char b[200];
    std::snprintf(b, sizeof(b), "  t = %6.2f / %.2f s  %6.1fx real time  solve %6.0f us  |e| = %.3f m", p.sim_time_s,
                  p.duration_s, p.realtime_factor, p.solve_us_last, p.position_error_m);
    if (tty_) {
      err_ << "\r" << b << std::flush;
      drawn_ = true;
    } else {
      err_ << b << "\n";
    }
  }
  // Ends the redrawn line.
  void finish() {
    if (drawn_) err_ << "\n";
    drawn_ = false;
  }

 private:
  std::ostream& err_;
  bool tty_;
  bool drawn_ = false;
  double last_wall_ = -1e9;
};

struct RunArgs {
  rig::SessionOptions opt;
  uint64_t seed = 0;
  int timeout_ms = 2000;
  bool no_wire = false;
  bool quiet = false;
};

struct ExportArgs {
  std::string log;
  std::string out;
  bool csv = true;
};

// CLI11 validator: one of the names.
CLI::IsMember names(std::vector<std::string> v) { return CLI::IsMember(std::move(v)); }

}  // namespace

int run_cli(const std::vector<std::string>& args_in, std::ostream& out, std::ostream& err) {
  CLI::App app{
      "nmpcm-rig: hardware-in-the-loop rig of the NMPCM quadrotor controller.\n"
      "Closes the loop between a MuJoCo quadrotor and the firmware (in-process, pty, QEMU or USB serial),\n"
      "records everything in an LCM log and reports tracking and timing figures. See docs/rig.md.",
      "nmpcm-rig"};
  app.require_subcommand(1);
  app.failure_message(CLI::FailureMessage::simple);

  // run
  RunArgs ra;
  CLI::App* run = app.add_subcommand("run", "Run one session: handshake, arming, the scenario in lockstep; "
                                            "writes OUT/{run.lcm, report.json, report.md, manifest.json}");
  run->add_option("--scenario", ra.opt.scenario, "Scenario name (see list-scenarios) or path to a .json file")
      ->capture_default_str();
  run->add_option("--controller", ra.opt.controller,
                  "pid | nmpc | nmpc-pid | nmpc-full | nmpc-ipopt (nmpc = nmpc-pid, the paper's NMPCM)")
      ->capture_default_str()
      ->check(names({"pid", "nmpc", "nmpc-pid", "nmpc-full", "nmpc-ipopt"}));
  run->add_option("--mcu", ra.opt.mcu, "Link to the MCU: emulated | pty | qemu | serial:PATH")->capture_default_str();
  run->add_option("--mode", ra.opt.mode, "Session mode: lockstep (the physics waits for each command)")
      ->capture_default_str()
      ->check(names({"lockstep", "realtime"}));
  auto* seed_opt = run->add_option("--seed", ra.seed, "Run seed (sensor noise); default: the scenario's seed");
  run->add_option("--delay", ra.opt.delay,
                  "Control delay before a command reaches the motors: zero | measured (the solve time the "
                  "firmware reports) | fixed:US")
      ->capture_default_str();
  run->add_option("--out", ra.opt.out_dir, "Output folder (default: a fresh folder under runs/)");
  run->add_option("--duration", ra.opt.duration_s, "Simulated seconds (default: the scenario's duration)")
      ->check(CLI::NonNegativeNumber);
  run->add_option("--horizon", ra.opt.horizon, "NMPC horizon N (0 = the firmware's default)")
      ->check(CLI::Range(0, 255));
  run->add_option("--timeout-ms", ra.timeout_ms, "Wall time to wait for each answer before failing")
      ->capture_default_str()
      ->check(CLI::Range(1, 600000));
  run->add_flag("--no-wire", ra.no_wire, "Do not record the raw wire bytes");
  run->add_flag("--virtual-cycles", ra.opt.virtual_cycles,
                "Emulated MCU: solve times from its virtual clock, so the log is bit-for-bit repeatable");
  run->add_option("--firmware-exe", ra.opt.link.firmware_host_exe, "pty: the nmpcm-mcu-host executable");
  run->add_option("--qemu-image", ra.opt.link.qemu_image, "qemu: the Cortex-M7 image (.elf)");
  run->add_option("--baud", ra.opt.link.baud, "serial: line speed")->capture_default_str();
  run->add_flag("-q,--quiet", ra.quiet, "No progress line (the summary and the report path are still printed)");

  // list-scenarios
  bool list_json = false;
  CLI::App* list = app.add_subcommand("list-scenarios", "List the scenario files (" + sim::scenario_dir() + ")");
  list->add_flag("--json", list_json, "One JSON object per scenario instead of a table");

  // export
  ExportArgs ea;
  CLI::App* exp = app.add_subcommand("export", "Export a run log to one CSV file per channel");
  exp->add_option("log", ea.log, "The run's log (OUT/run.lcm) or its folder")->required();
  exp->add_flag("--csv", ea.csv, "CSV per channel (the only format; the flag is accepted for clarity)");
  exp->add_option("--out", ea.out, "Folder for the CSV files (default: <log folder>/csv)");

  std::vector<std::string> args(args_in.rbegin(), args_in.rend());  // CLI11 parses a reversed vector
  try {
    app.parse(args);
  } catch (const CLI::ParseError& e) {
    return app.exit(e, out, err) == 0 ? 0 : 2;
  }

  if (*run) {
    if (*seed_opt) ra.opt.seed = ra.seed;
    ra.opt.command_timeout = std::chrono::milliseconds(ra.timeout_ms);
    ra.opt.record_wire = !ra.no_wire;
    ProgressPrinter progress(err, isatty(STDERR_FILENO) != 0 && &err == &std::cerr);
    if (!ra.quiet) ra.opt.on_progress = [&](const rig::Progress& p) { progress(p); };
    try {
      if (!ra.quiet) {
        err << "nmpcm-rig run: " << ra.opt.scenario << " / " << ra.opt.controller << " on " << ra.opt.mcu << " ("
            << ra.opt.mode << ", delay " << ra.opt.delay << ")\n";
      }
      const rig::SessionResult r = rig::run_session(ra.opt);
      progress.finish();
      print_summary(out, r);
      return 0;
    } catch (const std::exception& e) {
      progress.finish();
      err << "nmpcm-rig run: error: " << e.what() << "\n";
      return 1;
    }
  }

  if (*list) {
    try {
      const auto names_found = sim::list_scenarios();
      if (names_found.empty()) {
        err << "nmpcm-rig list-scenarios: no scenario files in " << sim::scenario_dir() << "\n";
        return 1;
      }
      size_t w = 4;
      for (const auto& n : names_found) w = std::max(w, n.size());
      if (!list_json) out << "scenarios in " << sim::scenario_dir() << ":\n";
      for (const auto& n : names_found) {
        std::string desc, problem;
        double duration = 0;
        try {
          const sim::Scenario s = sim::load_scenario(n);
          desc = s.description;
          duration = s.duration_s;
        } catch (const std::exception& e) {
          problem = e.what();
        }
        if (list_json) {
          nlohmann::json j = {{"name", n}, {"duration_s", duration}, {"description", desc}};
          if (!problem.empty()) j["error"] = problem;
          out << j.dump() << "\n";
        } else {
          char b[32];
          std::snprintf(b, sizeof(b), "%6.1f s", duration);
          out << "  " << n << std::string(w - n.size() + 2, ' ')
              << (problem.empty() ? std::string(b) + "  " + desc : "(invalid: " + problem + ")") << "\n";
        }
      }
      return 0;
    } catch (const std::exception& e) {
      err << "nmpcm-rig list-scenarios: error: " << e.what() << "\n";
      return 1;
    }
  }

  if (*exp) {
    try {
      std::string log = ea.log;
      if (std::filesystem::is_directory(log)) log += "/run.lcm";
      std::string dir = ea.out;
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
  return 2;
}

}  // namespace nmpcm::cli
