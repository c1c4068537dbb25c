// `nmpcm-rig wakeup`: this machine's wake-up latency, the way cyclictest measures it.
#include <CLI/CLI.hpp>

#include <fstream>
#include <ostream>

#include "commands.hpp"
#include "nmpcm/rig/timing.hpp"

namespace nmpcm::cli {

namespace {

class WakeupCommand final : public Command {
 public:
  explicit WakeupCommand(CLI::App& app) {
    sub = app.add_subcommand(
        "wakeup",
        "Measure this machine's wake-up latency the way cyclictest does (absolute-time sleeps one "
        "interval apart; how late each wake-up ran): the stalls behind real-time deadline misses");
    sub->add_option("--interval-us", wk_.interval_us, "Interval between wake-ups [us]")
        ->capture_default_str()
        ->check(CLI::Range(int64_t{50}, int64_t{1000000}));
    sub->add_option("--duration", wk_.duration_s, "Measured wall time [s]")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    sub->add_option(
           "--spin-us", wk_.spin_us,
           "Sleep until this long before each wake-up time, then busy-wait (run --spin-us)")
        ->capture_default_str()
        ->check(CLI::Range(int64_t{0}, int64_t{1000000}));
    sub->add_option("--cpu", wk_.cpu, "Pin the measuring thread to this CPU (default: not pinned)");
    sub->add_flag("--no-rt-priority", no_rt_, "Do not try SCHED_FIFO and mlockall");
    sub->add_option("--json", json_, "Also write the figures and the histogram to this JSON file");
  }

  int run(std::ostream& out, std::ostream& err) override {
    wk_.rt_priority = !no_rt_;
    const rig::WakeupResult r = rig::measure_wakeup(wk_);
    const nlohmann::json j = rig::wakeup_json(wk_, r);
    out << rig::wakeup_text(j);
    if (json_.empty()) return 0;
    std::ofstream f(json_);
    f << j.dump(2) << "\n";
    if (!f) {
      err << "nmpcm-rig wakeup: error: cannot write " << json_ << "\n";
      return 1;
    }
    return 0;
  }

 private:
  rig::WakeupOptions wk_;
  bool no_rt_ = false;
  std::string json_;
};

}  // namespace

std::unique_ptr<Command> add_wakeup_command(CLI::App& app) {
  return std::make_unique<WakeupCommand>(app);
}

}  // namespace nmpcm::cli
