#include "nmpcm/cli/cli.hpp"

#include <unistd.h>

#include <CLI/CLI.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <ostream>
#include <sstream>
#include <stdexcept>

#include "nmpcm/rig/failsafe_latency.hpp"
#include "nmpcm/rig/host_controller.hpp"
#include "nmpcm/rig/interrupt.hpp"
#include "nmpcm/rig/log_check.hpp"
#include "nmpcm/rig/realtime.hpp"
#include "nmpcm/rig/recorder.hpp"
#include "nmpcm/rig/replay.hpp"
#include "nmpcm/rig/report.hpp"
#include "nmpcm/rig/session.hpp"
#include "nmpcm/rig/timing.hpp"
#include "nmpcm/sim/scenario.hpp"
#include "render_cmd.hpp"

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
  const auto& lt = j["timing"]["latency_us"];
  if (lt.is_object()) {
    out << "  latency p50/p99 [us]: uplink " << fmt(lt["uplink"]["p50"], "%.0f") << "/" << fmt(lt["uplink"]["p99"], "%.0f")
        << ", solve " << fmt(lt["solve"]["p50"], "%.0f") << "/" << fmt(lt["solve"]["p99"], "%.0f") << ", downlink "
        << fmt(lt["downlink"]["p50"], "%.0f") << "/" << fmt(lt["downlink"]["p99"], "%.0f") << ", total "
        << fmt(lt["total"]["p50"], "%.0f") << "/" << fmt(lt["total"]["p99"], "%.0f") << "; deadline misses "
        << j["timing"]["deadline_misses"].dump() << "\n";
  }
  const auto& mr = j["mcu_resets"];
  if (mr.is_object() && mr.value("count", 0) > 0) {
    out << "  MCU resets: " << mr["count"].dump() << " (--on-reset " << mr["policy"].get<std::string>() << "), "
        << mr["ticks_without_control"].dump() << " ticks / " << fmt(mr["sim_time_without_control_s"], "%.3f")
        << " s without control\n";
  }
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
  double control_rate_hz = 0;  // > 0: --control-rate
  double cpi = 0;              // > 0: --cpi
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
  run->add_option("--mode", ra.opt.mode,
                  "Session mode: lockstep (the physics waits for each command) | realtime (physics paced by the "
                  "wall clock, each command applied when it arrives)")
      ->capture_default_str()
      ->check(names({"lockstep", "realtime"}));
  auto* seed_opt = run->add_option("--seed", ra.seed, "Run seed (sensor noise); default: the scenario's seed");
  run->add_option("--delay", ra.opt.delay,
                  "Control delay before a command reaches the motors: zero | measured (the solve time the "
                  "firmware reports) | fixed:US | qemu (--mcu qemu: the solve's instructions x --cpi / 600 MHz)")
      ->capture_default_str();
  run->add_option("--cpi", ra.cpi,
                  "--delay qemu: cycles per instruction of the Teensy 4.1 (default 2.74, the paper's calibration: "
                  "1.226 M instructions = 5.6 ms; float code may differ)")
      ->check(CLI::Range(0.01, 100.0));
  run->add_option("--out", ra.opt.out_dir, "Output folder (default: a fresh folder under runs/)");
  run->add_option("--duration", ra.opt.duration_s, "Simulated seconds (default: the scenario's duration)")
      ->check(CLI::NonNegativeNumber);
  run->add_option("--control-rate", ra.control_rate_hz,
                  "Control (sensor frame) rate [Hz], e.g. 1000; IMU and truth sensors at least as fast "
                  "(default: the scenario's control_period_s)")
      ->check(CLI::PositiveNumber);
  run->add_option("--spin-us", ra.opt.realtime_spin_us,
                  "realtime: busy-poll the link this long before each due time instead of sleeping")
      ->capture_default_str()
      ->check(CLI::Range(0, 100000));
  run->add_option("--horizon", ra.opt.horizon, "NMPC horizon N (0 = the firmware's default)")
      ->check(CLI::Range(0, 255));
  run->add_option("--timeout-ms", ra.timeout_ms, "Wall time to wait for each answer before failing")
      ->capture_default_str()
      ->check(CLI::Range(1, 600000));
  run->add_flag("--no-wire", ra.no_wire, "Do not record the raw wire bytes");
  bool no_rt = false;
  double reconnect_timeout_s = 30;  // --reconnect-timeout
  run->add_flag("--no-rt-priority", no_rt, "realtime: do not try SCHED_FIFO and mlockall")
      ->each([&](const std::string&) { ra.opt.realtime_priority = false; });
  run->add_option("--fault", ra.opt.fault,
                  "Seeded fault injection on the link, both directions (docs/reliability.md), e.g. "
                  "drop:0.01,corrupt:0.001,dup:0.001,delay:2000±500,burst:8@0.001");
  run->add_option("--resend", ra.opt.resend_limit,
                  "Timeout policy: resend an unanswered SensorFrame up to K times")->capture_default_str();
  run->add_option("--hold", ra.opt.hold_limit,
                  "Timeout policy: then hold the last command up to L ticks in a row, then abort")
      ->capture_default_str();
  run->add_option("--on-reset", ra.opt.on_reset,
                  "An MCU reset mid-run (lockstep): continue (re-handshake, re-arm, the gap recorded) or stop "
                  "(a clean end, exit status 3)")
      ->capture_default_str()
      ->check(CLI::IsMember({"continue", "stop"}));
  run->add_flag("--virtual-cycles", ra.opt.virtual_cycles,
                "Emulated MCU: solve times from its virtual clock, so the log is bit-for-bit repeatable");
  run->add_option("--firmware-exe", ra.opt.link.firmware_host_exe, "pty: the nmpcm-mcu-host executable");
  run->add_option("--qemu-image", ra.opt.link.qemu_image, "qemu: the Cortex-M7 image (.elf)");
  run->add_option("--baud", ra.opt.link.baud, "serial: line speed")->capture_default_str();
  run->add_flag("--reconnect", ra.opt.link.reconnect,
                "serial (lockstep): when the device disconnects (USB unplugged), wait for it to come back at "
                "the same path, re-handshake, re-arm and go on (the lost tick is held)");
  run->add_option("--reconnect-timeout", reconnect_timeout_s, "serial: how long --reconnect waits [s]")
      ->capture_default_str()
      ->check(CLI::PositiveNumber)
      ->each([&](const std::string&) {
        ra.opt.link.reconnect_timeout = std::chrono::milliseconds(static_cast<int64_t>(reconnect_timeout_s * 1000));
      });
  run->add_flag("-q,--quiet", ra.quiet, "No progress line (the summary and the report path are still printed)");

  // check
  std::string ck_log;
  bool ck_truncate = false;
  CLI::App* ck = app.add_subcommand("check", "Validate a run log: every event decodes, manifest first, the frame "
                                             "counters reconcile; reports the first bad byte offset");
  ck->add_option("log", ck_log, "The run's log (OUT/run.lcm) or its folder")->required();
  ck->add_flag("--truncate", ck_truncate, "Cut a damaged tail: keep the good prefix (the file is rewritten)");

  // failsafe-latency
  rig::FailsafeLatencyOptions fl;
  std::string fl_json;
  int fl_timeout = 0;
  CLI::App* fls = app.add_subcommand(
      "failsafe-latency",
      "Failsafe latency after link loss, in MCU time: last valid SensorFrame -> safe motor command, over N "
      "trials; prints min/p50/p99/max (docs/reliability.md)");
  fls->add_option("--mcu", fl.mcu, "emulated | pty | qemu | serial:PATH")->capture_default_str();
  fls->add_option("--trials", fl.trials, "Number of trials")->capture_default_str()->check(CLI::Range(1, 100000));
  fls->add_option("--sensor-timeout-ms", fl_timeout, "Config.sensor_timeout_ms (0 = the firmware's default, 50)")
      ->capture_default_str()
      ->check(CLI::Range(0, 2000));
  fls->add_option("--probe-us", fl.probe_us, "Period of the probe frames after the loss [us]")
      ->capture_default_str()
      ->check(CLI::Range(1, 100000));
  fls->add_option("--seed", fl.seed, "Phase of the loss on the emulated MCU's clock grid")->capture_default_str();
  fls->add_option("--json", fl_json, "Also write the figures (and every trial) to this JSON file");
  fls->add_option("--firmware-exe", fl.link.firmware_host_exe, "pty: the nmpcm-mcu-host executable");
  fls->add_option("--qemu-image", fl.link.qemu_image, "qemu: the Cortex-M7 image (.elf)");
  fls->add_flag("--rt-priority", fl.rt_priority,
                "Real links: try SCHED_FIFO, mlockall and CPU pinning for the rig (and nmpcm-mcu-host on pty)");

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

  // replay
  std::string rp_log, rp_out, rp_mcu = "emulated";
  bool rp_report = false, rp_redrive = false, rp_rerun = false, rp_virtual = false, rp_quiet = false;
  double rp_tolerance = 1e-4;
  int rp_timeout_ms = 2000;
  CLI::App* rp = app.add_subcommand("replay", "Learn from a recorded run: recompute its report, re-drive a "
                                              "controller with its sensor frames, or run it again");
  rp->add_option("log", rp_log, "The run's log (OUT/run.lcm) or its folder")->required();
  rp->add_flag("--report", rp_report,
               "Recompute every figure from the log alone (default when no other mode is given); "
               "checked against the run's report.json when it is next to the log");
  rp->add_flag("--redrive", rp_redrive,
               "Feed the recorded sensor frames, open loop and in lockstep, to the controller on --mcu and "
               "compare each command with the recorded one; exit status 1 when a channel exceeds --tolerance");
  rp->add_flag("--rerun", rp_rerun,
               "Run the manifest's session again (same scenario, controller, seeds, parameters) and compare the "
               "new log with the old one event for event");
  rp->add_option("--mcu", rp_mcu, "--redrive: emulated | pty | qemu | serial:PATH")->capture_default_str();
  rp->add_option("--tolerance", rp_tolerance, "--redrive: per-channel absolute tolerance [rad/s, N, N m]")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  rp->add_option("--timeout-ms", rp_timeout_ms, "--redrive: wall time to wait for each answer")
      ->capture_default_str()
      ->check(CLI::Range(1, 600000));
  rp->add_flag("--virtual-cycles", rp_virtual, "--redrive on the emulated MCU: virtual cycle counter");
  rp->add_option("--out", rp_out, "--report: write report.json/report.md here; --rerun: the new run's folder");
  rp->add_flag("-q,--quiet", rp_quiet, "--rerun: no progress line");

  // report
  std::vector<std::string> rep_runs;
  std::string rep_out;
  CLI::App* rep = app.add_subcommand(
      "report", "PNG plots, report.md and a self-contained report.html of one or more runs (overlaid)");
  rep->add_option("runs", rep_runs, "Run folders (or their run.lcm)")->required();
  rep->add_option("--out", rep_out, "Output folder (default: the run's folder/report for one run, else runs/report-...)");

  // compare
  std::string cmp_scenario = "paper-step", cmp_out, cmp_results, cmp_delay = "zero";
  std::vector<std::string> cmp_controllers;
  uint64_t cmp_seed = 0;
  bool cmp_quiet = false;
  CLI::App* cmp = app.add_subcommand(
      "compare", "Run one scenario with every controller and write the comparison table (docs/results.md)");
  cmp->add_option("--scenario", cmp_scenario, "Scenario name or path")->capture_default_str();
  cmp->add_option("--controllers", cmp_controllers,
                  "Controllers to run (default: pid nmpc-pid nmpc-full, and nmpc-ipopt when built)")
      ->check(names({"pid", "nmpc", "nmpc-pid", "nmpc-full", "nmpc-ipopt"}));
  cmp->add_option("--out", cmp_out, "Folder for the runs, one subfolder per controller (default: runs/compare-...)");
  cmp->add_option("--results", cmp_results, "Where to write the table (default: OUT/results.md)");
  cmp->add_option("--delay", cmp_delay, "zero | measured | fixed:US")->capture_default_str();
  auto* cmp_seed_opt = cmp->add_option("--seed", cmp_seed, "Run seed (default: the scenario's)");
  cmp->add_flag("-q,--quiet", cmp_quiet, "No progress lines");

  RenderArgs rna;
  CLI::App* rnd = add_render_command(app, rna);

  // wakeup
  rig::WakeupOptions wk;
  bool wk_no_rt = false;
  std::string wk_json;
  CLI::App* wake = app.add_subcommand(
      "wakeup", "Measure this machine's wake-up latency the way cyclictest does (absolute-time sleeps one "
                "interval apart; how late each wake-up ran): the stalls behind real-time deadline misses");
  wake->add_option("--interval-us", wk.interval_us, "Interval between wake-ups [us]")
      ->capture_default_str()
      ->check(CLI::Range(int64_t{50}, int64_t{1000000}));
  wake->add_option("--duration", wk.duration_s, "Measured wall time [s]")->capture_default_str()->check(CLI::PositiveNumber);
  wake->add_option("--spin-us", wk.spin_us,
                   "Sleep until this long before each wake-up time, then busy-wait (run --spin-us)")
      ->capture_default_str()
      ->check(CLI::Range(int64_t{0}, int64_t{1000000}));
  wake->add_option("--cpu", wk.cpu, "Pin the measuring thread to this CPU (default: not pinned)");
  wake->add_flag("--no-rt-priority", wk_no_rt, "Do not try SCHED_FIFO and mlockall");
  wake->add_option("--json", wk_json, "Also write the figures and the histogram to this JSON file");

  std::vector<std::string> args(args_in.rbegin(), args_in.rend());  // CLI11 parses a reversed vector
  try {
    app.parse(args);
  } catch (const CLI::ParseError& e) {
    return app.exit(e, out, err) == 0 ? 0 : 2;
  }

  if (*rnd) return run_render(rna, out, err);
  if (*wake) {
    wk.rt_priority = !wk_no_rt;
    const rig::WakeupResult r = rig::measure_wakeup(wk);
    const nlohmann::json j = rig::wakeup_json(wk, r);
    out << rig::wakeup_text(j);
    if (!wk_json.empty()) {
      std::ofstream f(wk_json);
      f << j.dump(2) << "\n";
      if (!f) {
        err << "nmpcm-rig wakeup: error: cannot write " << wk_json << "\n";
        return 1;
      }
    }
    return 0;
  }
  if (*run) {
    if (*seed_opt) ra.opt.seed = ra.seed;
    if (ra.cpi > 0) {
      if (ra.opt.delay != "qemu") {
        err << "nmpcm-rig run: --cpi goes with --delay qemu\n";
        return 2;
      }
      ra.opt.delay = "qemu:" + std::to_string(ra.cpi);
    }
    if (ra.control_rate_hz > 0) {
      try {
        ra.opt.scenario_json =
            rig::scenario_with_control_rate(sim::load_scenario(ra.opt.scenario).source_json, ra.control_rate_hz);
      } catch (const std::invalid_argument& e) {
        err << "nmpcm-rig run: " << e.what() << "\n";
        return 2;
      } catch (const std::exception& e) {
        err << "nmpcm-rig run: error: " << e.what() << "\n";
        return 1;
      }
    }
    ra.opt.command_timeout = std::chrono::milliseconds(ra.timeout_ms);
    ra.opt.record_wire = !ra.no_wire;
    ProgressPrinter progress(err, isatty(STDERR_FILENO) != 0 && &err == &std::cerr);
    if (!ra.quiet) ra.opt.on_progress = [&](const rig::Progress& p) { progress(p); };
    try {
      if (!ra.quiet) {
        err << "nmpcm-rig run: " << ra.opt.scenario << " / " << ra.opt.controller << " on " << ra.opt.mcu << " ("
            << ra.opt.mode << ", delay " << ra.opt.delay << ")\n";
      }
      rig::install_interrupt_handlers();  // Ctrl-C: a clean end, report marked interrupted
      const rig::SessionResult r = rig::run_session(ra.opt);
      progress.finish();
      print_summary(out, r);
      if (r.report.value("interrupted", false)) {
        err << "nmpcm-rig run: interrupted; the log and report.json are complete up to t = "
            << r.report.value("duration_s", 0.0) << " s\n";
        return 128 + rig::interrupt_signal();
      }
      if (r.report.contains("mcu_resets") && r.report["mcu_resets"].value("stopped", false)) {
        err << "nmpcm-rig run: " << r.report.value("error", std::string("stopped on an MCU reset"))
            << "; the log and report.json are complete up to t = " << r.report.value("duration_s", 0.0) << " s\n";
        return rig::kExitStoppedOnReset;
      }
      return 0;
    } catch (const std::exception& e) {
      progress.finish();
      err << "nmpcm-rig run: error: " << e.what() << "\n";
      return 1;
    }
  }

  if (*fls) {
    try {
      fl.sensor_timeout_ms = static_cast<uint16_t>(fl_timeout);
      const rig::FailsafeLatencyResult r = rig::measure_failsafe_latency(fl);
      out << rig::failsafe_latency_text(r);
      if (!fl_json.empty()) {
        std::ofstream f(fl_json);
        f << rig::failsafe_latency_json(r).dump(2) << "\n";
        if (!f) {
          err << "nmpcm-rig failsafe-latency: cannot write " << fl_json << "\n";
          return 1;
        }
      }
      return 0;
    } catch (const std::exception& e) {
      err << "nmpcm-rig failsafe-latency: error: " << e.what() << "\n";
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

  if (*ck) {
    std::string log = ck_log;
    if (std::filesystem::is_directory(log)) log += "/run.lcm";
    const rig::LogCheckResult c = rig::check_log_file(log, ck_truncate);
    out << log << ": " << c.events << " good events, " << c.good_bytes << " of " << c.file_bytes << " bytes"
        << (c.truncated ? " (truncated)" : "") << "\n";
    for (const auto& n : c.notes) out << "  " << n << "\n";
    if (c.bad_offset >= 0 && !c.truncated) out << "first bad event at byte offset " << c.bad_offset << "\n";
    for (const auto& p : c.problems) err << "nmpcm-rig check: " << p << "\n";
    out << (c.ok ? "OK" : (c.readable ? "READABLE (incomplete)" : "BAD")) << "\n";
    return c.ok ? 0 : 1;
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
  if (*rp) {
    try {
      std::string log_path = rp_log;
      if (std::filesystem::is_directory(log_path)) log_path += "/run.lcm";
      const rig::RunLog log = rig::read_log(log_path);
      const std::string incompatible = rig::check_log_compatible(log);
      if (!incompatible.empty()) {
        err << "nmpcm-rig replay: refused: " << log_path << ": " << incompatible << "\n";
        return 1;
      }
      if (!rp_redrive && !rp_rerun) rp_report = true;
      int status = 0;
      if (rp_report) {
        const nlohmann::json report = rig::compute_report(log);
        if (!rp_out.empty()) rig::write_report(rp_out, report);
        out << rig::report_markdown(report);
        const auto saved = std::filesystem::path(log_path).parent_path() / "report.json";
        if (std::filesystem::exists(saved)) {
          std::ifstream f(saved);
          const nlohmann::json old = nlohmann::json::parse(f, nullptr, false);
          if (old == report) {
            out << "\nreplay --report: every figure equals " << saved.string() << "\n";
          } else {
            out << "\nreplay --report: differs from " << saved.string() << ":\n";
            const nlohmann::json patch = nlohmann::json::diff(old, report);
            for (const auto& p : patch) out << "  " << p.dump() << "\n";
            status = 1;
          }
        }
      }
      if (rp_redrive) {
        rig::RedriveOptions o;
        o.mcu = rp_mcu;
        o.tolerance = rp_tolerance;
        o.command_timeout = std::chrono::milliseconds(rp_timeout_ms);
        o.virtual_cycles = rp_virtual;
        const rig::RedriveResult r = rig::redrive(log, o);
        out << rig::redrive_text(r, rp_tolerance);
        if (!r.pass) status = 1;
      }
      if (rp_rerun) {
        const nlohmann::json man = nlohmann::json::parse(log.manifest.json);
        rig::SessionOptions o = rig::options_from_manifest(man);
        o.out_dir = rp_out;
        ProgressPrinter progress(err, isatty(STDERR_FILENO) != 0 && &err == &std::cerr);
        if (!rp_quiet) o.on_progress = [&](const rig::Progress& p) { progress(p); };
        const rig::SessionResult r = rig::run_session(o);
        progress.finish();
        print_summary(out, r);
        const std::string diff = rig::compare_logs(log_path, r.log_path);
        if (diff.empty()) {
          out << "replay --rerun: the new log matches " << log_path << " event for event\n";
        } else {
          out << "replay --rerun: the new log differs from " << log_path << ": " << diff << "\n";
          if (o.virtual_cycles) {
            status = 1;
          } else {
            out << "  (the run was recorded without --virtual-cycles: reported solve times come from the host "
                   "clock and may differ)\n";
          }
        }
      }
      return status;
    } catch (const std::exception& e) {
      err << "nmpcm-rig replay: error: " << e.what() << "\n";
      return 1;
    }
  }

  if (*rep) {
    try {
      if (rep_out.empty()) {
        rep_out = rep_runs.size() == 1 && std::filesystem::is_directory(rep_runs[0])
                      ? rep_runs[0] + "/report"
                      : rig::fresh_run_dir("runs", "report", "overlay", 0);
      }
      const std::vector<std::string> files = rig::make_report(rep_runs, rep_out);
      out << "report of " << rep_runs.size() << " run(s) in " << rep_out << ":\n";
      for (const auto& f : files) out << "  " << f << "\n";
      return 0;
    } catch (const std::exception& e) {
      err << "nmpcm-rig report: error: " << e.what() << "\n";
      return 1;
    }
  }

  if (*cmp) {
    if (cmp_controllers.empty()) {
      cmp_controllers = {"pid", "nmpc-pid", "nmpc-full"};
      if (rig::have_ipopt_controller()) cmp_controllers.push_back("nmpc-ipopt");
    }
    if (cmp_out.empty()) cmp_out = rig::fresh_run_dir("runs", "compare-" + cmp_scenario, "all", cmp_seed);
    if (cmp_results.empty()) cmp_results = cmp_out + "/results.md";
    std::string command = "nmpcm-rig compare --scenario " + cmp_scenario + " --delay " + cmp_delay;
    if (*cmp_seed_opt) command += " --seed " + std::to_string(cmp_seed);
    command += " --controllers";
    for (const auto& c : cmp_controllers) command += " " + c;
    std::vector<nlohmann::json> reports;
    for (const auto& c : cmp_controllers) {
      rig::SessionOptions o;
      o.scenario = cmp_scenario;
      o.controller = c;
      o.delay = cmp_delay;
      if (*cmp_seed_opt) o.seed = cmp_seed;
      o.out_dir = cmp_out + "/" + c;
      o.command_timeout = std::chrono::milliseconds(10000);
      ProgressPrinter progress(err, isatty(STDERR_FILENO) != 0 && &err == &std::cerr);
      if (!cmp_quiet) {
        o.on_progress = [&](const rig::Progress& p) { progress(p); };
        err << "nmpcm-rig compare: " << cmp_scenario << " / " << c << "\n";
      }
      try {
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
      const auto parent = std::filesystem::path(cmp_results).parent_path();
      if (!parent.empty()) std::filesystem::create_directories(parent);
      std::ofstream f(cmp_results);
      if (!f) throw std::runtime_error("cannot write " + cmp_results);
      f << rig::comparison_markdown(reports, command);
      if (!f) throw std::runtime_error("cannot write " + cmp_results);
    } catch (const std::exception& e) {
      err << "nmpcm-rig compare: error: " << e.what() << "\n";
      return 1;
    }
    out << "comparison table: " << cmp_results << " (runs in " << cmp_out << ")\n";
    return 0;
  }
  return 2;
}

}  // namespace nmpcm::cli
