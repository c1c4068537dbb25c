#include "cli_output.hpp"

#include "nmpcm/rig/latency_report.hpp"

#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <iostream>

namespace nmpcm::cli {

namespace {

std::string fmt(const nlohmann::json& v, const char* f) {
  if (v.is_null()) return "-";
  if (!v.is_number()) return v.dump();
  char b[64];
  std::snprintf(b, sizeof(b), f, v.get<double>());
  return b;
}

}  // namespace

void print_summary(std::ostream& out, const rig::SessionResult& r) {
  const auto& j = r.report;
  const auto& t = j["tracking"];
  const auto& s = j["timing"]["solve_us"];
  out << "scenario " << j["scenario"].get<std::string>() << ", controller "
      << j["controller"].get<std::string>() << ", mcu " << j["mcu"].get<std::string>() << ", "
      << j["mode"].get<std::string>() << ", seed " << j["seed"].dump() << ", delay "
      << j["delay"].get<std::string>() << "\n";
  out << "  simulated " << fmt(j["duration_s"], "%.2f") << " s in " << fmt(j["wall_s"], "%.2f")
      << " s wall (" << fmt(j["realtime_factor"], "%.1f") << "x real time), "
      << j["timing"]["ticks"].dump() << " ticks\n";
  out << "  tracking (position error norm, step " << fmt(t["step_size_m"], "%.3g") << " m): ISE "
      << fmt(t["ise"], "%.4g") << ", IAE " << fmt(t["iae"], "%.4g") << ", ITAE "
      << fmt(t["itae"], "%.4g") << ", ITSE " << fmt(t["itse"], "%.4g") << "\n";
  out << "  overshoot " << fmt(t["overshoot_pct"], "%.2f") << " %, rise time "
      << fmt(t["rise_time_s"], "%.3f") << " s, settling time (5 %) "
      << fmt(t["settling_time_s"], "%.3f") << " s, final error " << fmt(t["final_error_m"], "%.3g")
      << " m\n";
  out << "  U max " << fmt(t["u_max"][0], "%.3f") << " N, " << fmt(t["u_max"][1], "%.4f") << " / "
      << fmt(t["u_max"][2], "%.4f") << " / " << fmt(t["u_max"][3], "%.4f")
      << " N m; input-bound violations " << j["constraints"]["input_violations"].dump() << "\n";
  out << "  solve time p50 " << fmt(s["p50"], "%.0f") << " us, p99 " << fmt(s["p99"], "%.0f")
      << " us, max " << fmt(s["max"], "%.0f") << " us; QP iterations p50 "
      << fmt(j["timing"]["qp_iterations"]["p50"], "%.0f") << ", max "
      << fmt(j["timing"]["qp_iterations"]["max"], "%.0f") << "\n";
  const auto& l = j["link"];
  out << "  link: " << l["frames_sent"].dump() << " frames sent, " << l["frames_received"].dump()
      << " received, " << l["crc_errors"].dump() << " CRC errors, " << l["dropped"].dump()
      << " dropped, " << l["timeouts"].dump() << " timeouts\n";
  const auto& lt = j["timing"]["latency_us"];
  if (lt.is_object()) {
    out << "  latency p50/p99 [us]: uplink " << fmt(lt["uplink"]["p50"], "%.0f") << "/"
        << fmt(lt["uplink"]["p99"], "%.0f") << ", solve " << fmt(lt["solve"]["p50"], "%.0f") << "/"
        << fmt(lt["solve"]["p99"], "%.0f") << ", downlink " << fmt(lt["downlink"]["p50"], "%.0f")
        << "/" << fmt(lt["downlink"]["p99"], "%.0f") << ", total "
        << fmt(lt["total"]["p50"], "%.0f") << "/" << fmt(lt["total"]["p99"], "%.0f")
        << "; deadline misses " << j["timing"]["deadline_misses"].dump() << "\n";
    const std::string cause = rig::miss_cause_line(j["timing"]);
    if (!cause.empty()) out << "  " << cause << "\n";
  }
  const auto& mr = j["mcu_resets"];
  if (mr.is_object() && mr.value("count", 0) > 0) {
    out << "  MCU resets: " << mr["count"].dump() << " (--on-reset "
        << mr["policy"].get<std::string>() << "), " << mr["ticks_without_control"].dump()
        << " ticks / " << fmt(mr["sim_time_without_control_s"], "%.3f") << " s without control\n";
  }
  out << "report: " << r.out_dir << "/report.md (report.json, run.lcm, manifest.json)\n";
}

ProgressPrinter::ProgressPrinter(std::ostream& err)
    : err_(err), tty_(isatty(STDERR_FILENO) != 0 && &err == &std::cerr) {}

void ProgressPrinter::operator()(const rig::Progress& p) {
  if (!tty_) {
    if (p.wall_s - last_wall_ < 2.0) return;
    last_wall_ = p.wall_s;
  }
  char b[200];
  std::snprintf(b, sizeof(b),
                "  t = %6.2f / %.2f s  %6.1fx real time  solve %6.0f us  |e| = %.3f m",
                p.sim_time_s, p.duration_s, p.realtime_factor, p.solve_us_last, p.position_error_m);
  if (tty_) {
    err_ << "\r" << b << std::flush;
    drawn_ = true;
  } else {
    err_ << b << "\n";
  }
}

void ProgressPrinter::finish() {
  if (drawn_) err_ << "\n";
  drawn_ = false;
}

void print_log_check(std::ostream& out, std::ostream& err, const std::string& log,
                     const rig::LogCheckResult& c) {
  out << log << ": " << c.events << " good events, " << c.good_bytes << " of " << c.file_bytes
      << " bytes" << (c.truncated ? " (truncated)" : "") << "\n";
  for (const auto& n : c.notes) out << "  " << n << "\n";
  if (c.bad_offset >= 0 && !c.truncated)
    out << "first bad event at byte offset " << c.bad_offset << "\n";
  for (const auto& p : c.problems) err << "nmpcm-rig check: " << p << "\n";
  out << (c.ok ? "OK" : (c.readable ? "READABLE (incomplete)" : "BAD")) << "\n";
}

nlohmann::json log_check_json(const rig::LogCheckResult& c) {
  return {{"ok", c.ok},
          {"readable", c.readable},
          {"events", c.events},
          {"good_bytes", c.good_bytes},
          {"file_bytes", c.file_bytes},
          {"bad_offset", c.bad_offset},
          {"has_end", c.has_end},
          {"problems", c.problems},
          {"notes", c.notes}};
}

std::string log_path_of(const std::string& arg) {
  return std::filesystem::is_directory(arg) ? arg + "/run.lcm" : arg;
}

const std::vector<std::string>& controller_names() {
  static const std::vector<std::string> names = {"pid", "nmpc", "nmpc-pid", "nmpc-full",
                                                 "nmpc-ipopt"};
  return names;
}

}  // namespace nmpcm::cli
