// `nmpcm-rig failsafe-latency`: last valid SensorFrame -> safe motor command after
// link loss, in MCU time, over N trials (docs/reliability.md).
#include <CLI/CLI.hpp>

#include <fstream>
#include <ostream>

#include "commands.hpp"
#include "nmpcm/rig/failsafe_latency.hpp"

namespace nmpcm::cli {

namespace {

class FailsafeLatencyCommand final : public Command {
 public:
  explicit FailsafeLatencyCommand(CLI::App& app) {
    sub = app.add_subcommand("failsafe-latency",
                             "Failsafe latency after link loss, in MCU time: last valid "
                             "SensorFrame -> safe motor command, over N "
                             "trials; prints min/p50/p99/max (docs/reliability.md)");
    sub->add_option("--mcu", fl_.mcu, "emulated | pty | qemu | serial:PATH")->capture_default_str();
    sub->add_option("--trials", fl_.trials, "Number of trials")
        ->capture_default_str()
        ->check(CLI::Range(1, 100000));
    sub->add_option("--sensor-timeout-ms", timeout_ms_,
                    "Config.sensor_timeout_ms (0 = the firmware's default, 50)")
        ->capture_default_str()
        ->check(CLI::Range(0, 2000));
    sub->add_option("--probe-us", fl_.probe_us, "Period of the probe frames after the loss [us]")
        ->capture_default_str()
        ->check(CLI::Range(1, 100000));
    sub->add_option("--seed", fl_.seed, "Phase of the loss on the emulated MCU's clock grid")
        ->capture_default_str();
    sub->add_option("--json", json_, "Also write the figures (and every trial) to this JSON file");
    sub->add_option("--firmware-exe", fl_.link.firmware_host_exe,
                    "pty: the nmpcm-mcu-host executable");
    sub->add_option("--qemu-image", fl_.link.qemu_image, "qemu: the Cortex-M7 image (.elf)");
    sub->add_flag("--rt-priority", fl_.rt_priority,
                  "Real links: try SCHED_FIFO, mlockall and CPU pinning for the rig (and "
                  "nmpcm-mcu-host on pty)");
  }

  int run(std::ostream& out, std::ostream& err) override {
    try {
      fl_.sensor_timeout_ms = static_cast<uint16_t>(timeout_ms_);
      const rig::FailsafeLatencyResult r = rig::measure_failsafe_latency(fl_);
      out << rig::failsafe_latency_text(r);
      if (!json_.empty()) {
        std::ofstream f(json_);
        f << rig::failsafe_latency_json(r).dump(2) << "\n";
        if (!f) {
          err << "nmpcm-rig failsafe-latency: cannot write " << json_ << "\n";
          return 1;
        }
      }
      return 0;
    } catch (const std::exception& e) {
      err << "nmpcm-rig failsafe-latency: error: " << e.what() << "\n";
      return 1;
    }
  }

 private:
  rig::FailsafeLatencyOptions fl_;
  std::string json_;
  int timeout_ms_ = 0;
};

}  // namespace

std::unique_ptr<Command> add_failsafe_latency_command(CLI::App& app) {
  return std::make_unique<FailsafeLatencyCommand>(app);
}

}  // namespace nmpcm::cli
