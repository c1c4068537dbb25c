#include "nmpcm/rig/session_options.hpp"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>

#include "nmpcm/rig/session.hpp"

namespace nmpcm::rig {

namespace proto = nmpcm::protocol;

DelayPolicy DelayPolicy::parse(const std::string& text) {
  DelayPolicy d;
  if (text == "zero") return d;
  if (text == "measured") {
    d.kind = Kind::kMeasured;
    return d;
  }
  if (text.rfind("fixed:", 0) == 0) {
    const std::string n = text.substr(6);
    char* end = nullptr;
    const long long us = std::strtoll(n.c_str(), &end, 10);
    if (!n.empty() && end && *end == '\0' && us >= 0) {
      d.kind = Kind::kFixed;
      d.fixed_us = us;
      return d;
    }
  }
  if (text == "qemu" || text.rfind("qemu:", 0) == 0) {
    d.kind = Kind::kQemu;
    if (text.size() > 4) {
      const std::string n = text.substr(5);
      char* end = nullptr;
      const double cpi = std::strtod(n.c_str(), &end);
      if (n.empty() || !end || *end != '\0' || !(cpi > 0.0) || !(cpi < 100.0)) {
        throw SessionError("--delay '" + text +
                           "': the cycles per instruction must be a number in (0, 100)");
      }
      d.cpi = cpi;
    }
    return d;
  }
  throw SessionError(
      "--delay '" + text +
      "': expected zero, measured, fixed:US (microseconds >= 0) or qemu[:CPI] (--mcu qemu)");
}

int64_t DelayPolicy::qemu_delay_us(uint32_t instructions) const {
  return std::llround(static_cast<double>(instructions) * cpi / kTeensyClockMhz);
}

std::string DelayPolicy::to_string() const {
  switch (kind) {
    case Kind::kZero:
      return "zero";
    case Kind::kMeasured:
      return "measured";
    case Kind::kFixed:
      return "fixed:" + std::to_string(fixed_us);
    case Kind::kQemu: {
      char buf[32];
      std::snprintf(buf, sizeof buf, "qemu:%g", cpi);
      return buf;
    }
  }
  return "?";
}

ControllerChoice ControllerChoice::parse(const std::string& t) {
  ControllerChoice c;
  if (t == "pid") {
    c.name = "pid";
    c.mcu_kind = proto::ControllerKind::kPid;
  } else if (t == "nmpc" || t == "nmpc-pid") {
    c.name = "nmpc-pid";
    c.mcu_kind = proto::ControllerKind::kNmpcPid;
  } else if (t == "nmpc-full") {
    c.name = "nmpc-full";
    c.mcu_kind = proto::ControllerKind::kNmpcFull;
  } else if (t == "nmpc-ipopt") {
    c.name = "nmpc-ipopt";
    c.mcu_kind = proto::ControllerKind::kHold;
    c.host_ipopt = true;
  } else {
    throw SessionError("--controller '" + t +
                       "': expected pid, nmpc, nmpc-pid, nmpc-full or nmpc-ipopt");
  }
  return c;
}

SessionMode parse_session_mode(const std::string& text) {
  if (text == "lockstep") return SessionMode::kLockstep;
  if (text == "realtime") return SessionMode::kRealtime;
  throw SessionError("--mode '" + text + "': expected lockstep or realtime");
}

protocol::PidGains parse_pid_gains(const std::string& text) {
  if (text == "tuned") return protocol::PidGains::kTuned;
  if (text == "paper") return protocol::PidGains::kPaper;
  throw SessionError("--pid-gains '" + text + "': expected tuned or paper");
}

const char* to_string(SessionMode mode) {
  return mode == SessionMode::kRealtime ? "realtime" : "lockstep";
}

PollMode parse_poll_mode(const std::string& text) {
  if (text == "auto") return PollMode::kAuto;
  if (text == "busy") return PollMode::kBusy;
  if (text == "sleep") return PollMode::kSleep;
  throw SessionError("--poll '" + text + "': expected auto, busy or sleep");
}

const char* to_string(PollMode mode) {
  switch (mode) {
    case PollMode::kBusy:
      return "busy";
    case PollMode::kSleep:
      return "sleep";
    default:
      return "auto";
  }
}

OnReset parse_on_reset(const std::string& text) {
  if (text == "continue") return OnReset::kContinue;
  if (text == "stop") return OnReset::kStop;
  throw SessionError("--on-reset '" + text + "': expected continue or stop");
}

const char* to_string(OnReset policy) {
  return policy == OnReset::kStop ? "stop" : "continue";
}

std::optional<faults::FaultSpec> parse_fault_option(const std::string& text) {
  if (text.empty()) return std::nullopt;
  try {
    return faults::parse_fault_spec(text);
  } catch (const faults::FaultSpecError& e) {
    throw SessionError(std::string("--fault: ") + e.what());
  }
}

void check_session_options(const SessionOptions& o) {
  const bool realtime = o.mode == SessionMode::kRealtime;
  if (realtime && o.controller.host_ipopt) {
    throw SessionError(
        "--mode realtime: nmpc-ipopt solves on the host inside the loop; use lockstep");
  }
  if (o.delay.kind == DelayPolicy::Kind::kQemu && o.mcu != "qemu") {
    throw SessionError(
        "--delay qemu needs --mcu qemu: only the emulated Cortex-M7 reports instruction counts "
        "(its solve_cycles under -icount shift=0)");
  }
  if (realtime && o.delay.kind != DelayPolicy::Kind::kZero) {
    throw SessionError("--mode realtime: the delay is the real one; --delay must be zero");
  }
  if (o.resend_limit < 0 || o.hold_limit < 0)
    throw SessionError("--resend/--hold: limits must be >= 0");
}

std::string fresh_run_dir(const std::string& base, const std::string& scenario,
                          const std::string& controller, uint64_t seed) {
  std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  char stamp[32];
  std::strftime(stamp, sizeof(stamp), "%Y%m%d-%H%M%S", &tm);
  std::string name =
      std::string(stamp) + "-" + scenario + "-" + controller + "-s" + std::to_string(seed);
  for (char& c : name)
    if (c == '/' || c == ' ') c = '_';
  std::string dir = base + "/" + name;
  for (int n = 2; std::filesystem::exists(dir); ++n)
    dir = base + "/" + name + "-" + std::to_string(n);
  return dir;
}

SessionOptions options_from_manifest(const nlohmann::json& man) {
  SessionOptions o;
  try {
    o.scenario = man.at("scenario").get<std::string>();
    o.scenario_json = man.value("scenario_json", std::string());
    o.controller = ControllerChoice::parse(man.at("controller").get<std::string>());
    o.mcu = man.at("mcu").get<std::string>();
    o.mode = parse_session_mode(man.at("mode").get<std::string>());
    o.seed = man.at("seed").get<uint64_t>();
    o.delay = DelayPolicy::parse(man.value("delay", std::string("zero")));
    o.duration_s = man.value("duration_override_s", 0.0);
    o.horizon = man.value("horizon", 0);
    o.pid_gains = man.value("pid_gains", std::string("tuned"));
    // Logs from before Config carried the delays: the firmware's defaults.
    o.ekf_delays = man.value("ekf_delays", std::string("firmware"));
    o.command_timeout = std::chrono::milliseconds(man.value("command_timeout_ms", 2000));
    o.record_wire = man.value("record_wire", true);
    o.virtual_cycles = man.value("virtual_cycles", false);
    // Logs from before trajectories carry no key: they flew setpoints.
    o.upload_trajectory = man.value("reference_source", std::string("setpoint")) == "trajectory";
    o.fault = parse_fault_option(man.value("fault", std::string()));
    o.resend_limit = man.value("resend_limit", 3);
    o.hold_limit = man.value("hold_limit", 10);
    o.on_reset = parse_on_reset(man.value("on_reset", std::string("continue")));
    // A rerun asks for the poll mode the run asked for (auto decides anew on this machine).
    if (man.contains("rt") && man["rt"].contains("poll") && man["rt"]["poll"].is_object())
      o.poll = parse_poll_mode(man["rt"]["poll"].value("requested", std::string("auto")));
    // And the kernel workers' boost it asked for (auto decides anew too).
    if (man.contains("rt") && man["rt"].contains("kworker_boost") &&
        man["rt"]["kworker_boost"].is_object()) {
      o.boost_kworkers =
          parse_boost_mode(man["rt"]["kworker_boost"].value("requested", std::string("auto")));
      o.kworker_priority = man["rt"]["kworker_boost"].value("priority_option", 0);
    }
  } catch (const nlohmann::json::exception& e) {
    throw SessionError(std::string("manifest: missing or malformed key: ") + e.what());
  }
  return o;
}

}  // namespace nmpcm::rig
