// `nmpcm-rig run`: one session (handshake, arming, the scenario), its summary.
#include <CLI/CLI.hpp>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <ostream>
#include <sstream>
#include <stdexcept>

#include "cli_output.hpp"
#include "commands.hpp"
#include "nmpcm/rig/interrupt.hpp"
#include "nmpcm/rig/realtime.hpp"
#include "nmpcm/rig/session.hpp"
#include "nmpcm/sim/scenario.hpp"

namespace nmpcm::cli {

namespace {

void write_text_file(const std::string& path, const std::string& text) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f << text;
  if (!f) throw std::runtime_error("cannot write " + path);
}

class RunCommand final : public Command {
 public:
  explicit RunCommand(CLI::App& app);
  int run(std::ostream& out, std::ostream& err) override;

 private:
  // The options CLI11 cannot type itself, parsed once into opt_ (SessionError: status 1).
  void type_options();
  // --check-log: OUT/check.out and OUT/check.json of the session's log.
  static void check_log(std::ostream& out, const rig::SessionResult& r);

  rig::SessionOptions opt_;  // the typed options the session takes
  // Text of the options parsed by the rig's own parsers (their errors name the option).
  std::string controller_ = "nmpc-pid";
  std::string mode_ = "lockstep";
  std::string delay_ = "zero";
  std::string fault_;
  std::string on_reset_ = "continue";
  std::string poll_ = "auto";
  std::string boost_kworkers_ = "auto";
  std::string reference_ = "trajectory";
  CLI::Option* seed_opt_ = nullptr;
  uint64_t seed_ = 0;
  int timeout_ms_ = 2000;
  bool no_wire_ = false;
  bool no_rt_ = false;
  bool quiet_ = false;
  bool check_log_ = false;
  double control_rate_hz_ = 0;       // > 0: --control-rate
  double cpi_ = 0;                   // > 0: --cpi
  double reconnect_timeout_s_ = 30;  // --reconnect-timeout
};

RunCommand::RunCommand(CLI::App& app) {
  sub = app.add_subcommand("run",
                           "Run one session: handshake, arming, the scenario in lockstep; "
                           "writes OUT/{run.lcm, report.json, report.md, manifest.json}");
  CLI::App* run = sub;
  run->add_option("--scenario", opt_.scenario,
                  "Scenario name (see list-scenarios) or path to a .json file")
      ->capture_default_str();
  run->add_option(
         "--controller", controller_,
         "pid | nmpc | nmpc-pid | nmpc-full | nmpc-ipopt (nmpc = nmpc-pid, the paper's NMPCM)")
      ->capture_default_str()
      ->check(CLI::IsMember(controller_names()));
  run->add_option("--mcu", opt_.mcu, "Link to the MCU: emulated | pty | qemu | serial:PATH")
      ->capture_default_str();
  run->add_option("--mode", mode_,
                  "Session mode: lockstep (the physics waits for each command) | realtime (physics "
                  "paced by the "
                  "wall clock, each command applied when it arrives)")
      ->capture_default_str()
      ->check(CLI::IsMember({"lockstep", "realtime"}));
  seed_opt_ =
      run->add_option("--seed", seed_, "Run seed (sensor noise); default: the scenario's seed");
  run->add_option(
         "--delay", delay_,
         "Control delay before a command reaches the motors: zero | measured (the solve time the "
         "firmware reports) | fixed:US | qemu (--mcu qemu: the solve's instructions x --cpi / 600 "
         "MHz)")
      ->capture_default_str();
  run->add_option("--cpi", cpi_,
                  "--delay qemu: cycles per instruction of the Teensy 4.1 (default 2.74, the "
                  "paper's calibration: "
                  "1.226 M instructions = 5.6 ms; float code may differ)")
      ->check(CLI::Range(0.01, 100.0));
  run->add_option("--out", opt_.out_dir, "Output folder (default: a fresh folder under runs/)");
  run->add_option("--duration", opt_.duration_s,
                  "Simulated seconds (default: the scenario's duration)")
      ->check(CLI::NonNegativeNumber);
  run->add_option(
         "--control-rate", control_rate_hz_,
         "Control (sensor frame) rate [Hz], e.g. 1000; IMU and truth sensors at least as fast "
         "(default: the scenario's control_period_s)")
      ->check(CLI::PositiveNumber);
  run->add_option("--spin-us", opt_.realtime_spin_us,
                  "realtime: busy-poll the link this long before each due time instead of sleeping")
      ->capture_default_str()
      ->check(CLI::Range(0, 100000));
  run->add_option("--poll", poll_,
                  "realtime: how the rig and nmpcm-mcu-host wait for bytes: busy (spin on "
                  "non-blocking reads while a tick is due) | sleep (block in the read) | auto "
                  "(busy with >= 2 CPUs, else sleep); docs/link.md")
      ->capture_default_str()
      ->check(CLI::IsMember({"auto", "busy", "sleep"}));
  run->add_option("--boost-kworkers", boost_kworkers_,
                  "realtime: raise the kernel's unbound workqueue workers (kworker/u*, which "
                  "move a pty's bytes) to SCHED_FIFO for the run: on | off | auto (on over pty "
                  "with CAP_SYS_NICE and >= 2 CPUs); restored at the end; docs/link.md")
      ->capture_default_str()
      ->check(CLI::IsMember({"auto", "on", "off"}));
  run->add_option("--kworker-priority", opt_.kworker_priority,
                  "realtime: the raised workers' SCHED_FIFO priority (0 = one above the rig's: 41; "
                  "docs/link.md)")
      ->capture_default_str()
      ->check(CLI::Range(0, 99));
  run->add_option("--wakeup-sample", opt_.wakeup_sample_s,
                  "realtime: seconds of wake-up latency sampled at the start (report.json "
                  "timing.rt.wakeup; 0 = none)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 60.0));
  run->add_option("--horizon", opt_.horizon, "NMPC horizon N (0 = the firmware's default)")
      ->check(CLI::Range(0, 255));
  run->add_option("--pid-gains", opt_.pid_gains,
                  "The PID's gain set (pid, and nmpc-pid's references): tuned, or paper (the "
                  "paper's own cascaded PID)")
      ->capture_default_str()
      ->check(CLI::IsMember({"tuned", "paper"}));
  run->add_option("--ekf-delays", opt_.ekf_delays,
                  "The EKF's flow and range delays sent in Config: sensors (each reading's age "
                  "from the scenario's sensor rates and delays), or firmware (none sent: the "
                  "firmware's 15 ms flow, 0 range)")
      ->capture_default_str()
      ->check(CLI::IsMember({"sensors", "firmware"}));
  run->add_option("--timeout-ms", timeout_ms_, "Wall time to wait for each answer before failing")
      ->capture_default_str()
      ->check(CLI::Range(1, 600000));
  run->add_flag("--no-wire", no_wire_, "Do not record the raw wire bytes");
  run->add_flag("--no-rt-priority", no_rt_, "realtime: do not try SCHED_FIFO and mlockall");
  run->add_option("--fault", fault_,
                  "Seeded fault injection on the link, both directions (docs/reliability.md), e.g. "
                  "drop:0.01,corrupt:0.001,dup:0.001,delay:2000±500,burst:8@0.001");
  run->add_option("--resend", opt_.resend_limit,
                  "Timeout policy: resend an unanswered SensorFrame up to K times")
      ->capture_default_str();
  run->add_option("--hold", opt_.hold_limit,
                  "Timeout policy: then hold the last command up to L ticks in a row, then abort")
      ->capture_default_str();
  run->add_option("--on-reset", on_reset_,
                  "An MCU reset mid-run (lockstep): continue (re-handshake, re-arm, the gap "
                  "recorded) or stop "
                  "(a clean end, exit status 3)")
      ->capture_default_str()
      ->check(CLI::IsMember({"continue", "stop"}));
  run->add_flag(
      "--virtual-cycles", opt_.virtual_cycles,
      "Emulated MCU: solve times from its virtual clock, so the log is bit-for-bit repeatable");
  run->add_option("--reference", reference_,
                  "What the MCU is given: the scenario's reference as a trajectory uploaded at "
                  "arming (the whole horizon known on the MCU), or a setpoint in each frame")
      ->capture_default_str()
      ->check(CLI::IsMember({"trajectory", "setpoint"}));
  run->add_option("--firmware-exe", opt_.link.firmware_host_exe,
                  "pty: the nmpcm-mcu-host executable");
  run->add_option("--qemu-image", opt_.link.qemu_image, "qemu: the Cortex-M7 image (.elf)");
  run->add_option("--baud", opt_.link.baud, "serial: line speed")->capture_default_str();
  run->add_flag(
      "--reconnect", opt_.link.reconnect,
      "serial (lockstep): when the device disconnects (USB unplugged), wait for it to come back at "
      "the same path, re-handshake, re-arm and go on (the lost tick is held)");
  run->add_option("--reconnect-timeout", reconnect_timeout_s_,
                  "serial: how long --reconnect waits [s]")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  run->add_flag("--check-log", check_log_,
                "After the session, check OUT/run.lcm as `nmpcm-rig check` does, in this process: "
                "its output to OUT/check.out, the verdict to OUT/check.json (the exit status does "
                "not change)");
  run->add_flag("-q,--quiet", quiet_,
                "No progress line (the summary and the report path are still printed)");
}

void RunCommand::type_options() {
  opt_.controller = rig::ControllerChoice::parse(controller_);
  opt_.upload_trajectory = reference_ == "trajectory";
  opt_.mode = rig::parse_session_mode(mode_);
  opt_.delay = rig::DelayPolicy::parse(delay_);
  opt_.fault = rig::parse_fault_option(fault_);
  opt_.on_reset = rig::parse_on_reset(on_reset_);
  opt_.poll = rig::parse_poll_mode(poll_);
  opt_.boost_kworkers = rig::parse_boost_mode(boost_kworkers_);
}

void RunCommand::check_log(std::ostream& out, const rig::SessionResult& r) {
  const rig::LogCheckResult c = rig::check_log_file(r.log_path, false);
  const std::filesystem::path dir(r.out_dir);
  std::ostringstream text;
  print_log_check(text, text, r.log_path, c);
  write_text_file((dir / "check.out").string(), text.str());
  write_text_file((dir / "check.json").string(), log_check_json(c).dump(2) + "\n");
  out << "log check: " << (c.ok ? "OK" : (c.readable ? "READABLE (incomplete)" : "BAD")) << " ("
      << (dir / "check.out").string() << ")\n";
}

int RunCommand::run(std::ostream& out, std::ostream& err) {
  if (*seed_opt_) opt_.seed = seed_;
  if (cpi_ > 0) {
    if (delay_ != "qemu") {
      err << "nmpcm-rig run: --cpi goes with --delay qemu\n";
      return 2;
    }
    delay_ = "qemu:" + std::to_string(cpi_);
  }
  if (control_rate_hz_ > 0) {
    try {
      opt_.scenario_json = rig::scenario_with_control_rate(
          sim::load_scenario(opt_.scenario).source_json, control_rate_hz_);
    } catch (const std::invalid_argument& e) {
      err << "nmpcm-rig run: " << e.what() << "\n";
      return 2;
    } catch (const std::exception& e) {
      err << "nmpcm-rig run: error: " << e.what() << "\n";
      return 1;
    }
  }
  opt_.command_timeout = std::chrono::milliseconds(timeout_ms_);
  opt_.record_wire = !no_wire_;
  if (no_rt_) opt_.realtime_priority = false;
  opt_.link.reconnect_timeout =
      std::chrono::milliseconds(static_cast<int64_t>(reconnect_timeout_s_ * 1000));
  ProgressPrinter progress(err);
  if (!quiet_) opt_.on_progress = [&](const rig::Progress& p) { progress(p); };
  try {
    if (!quiet_) {
      err << "nmpcm-rig run: " << opt_.scenario << " / " << controller_ << " on " << opt_.mcu
          << " (" << mode_ << ", delay " << delay_ << ")\n";
    }
    type_options();
    rig::install_interrupt_handlers();  // Ctrl-C: a clean end, report marked interrupted
    const rig::SessionResult r = rig::run_session(opt_);
    progress.finish();
    print_summary(out, r);
    if (check_log_) check_log(out, r);
    if (r.report.value("interrupted", false)) {
      err << "nmpcm-rig run: interrupted; the log and report.json are complete up to t = "
          << r.report.value("duration_s", 0.0) << " s\n";
      return 128 + rig::interrupt_signal();
    }
    if (r.report.contains("mcu_resets") && r.report["mcu_resets"].value("stopped", false)) {
      err << "nmpcm-rig run: " << r.report.value("error", std::string("stopped on an MCU reset"))
          << "; the log and report.json are complete up to t = "
          << r.report.value("duration_s", 0.0) << " s\n";
      return rig::kExitStoppedOnReset;
    }
    return 0;
  } catch (const std::exception& e) {
    progress.finish();
    err << "nmpcm-rig run: error: " << e.what() << "\n";
    return 1;
  }
}

}  // namespace

std::unique_ptr<Command> add_run_command(CLI::App& app) {
  return std::make_unique<RunCommand>(app);
}

}  // namespace nmpcm::cli
