#include "nmpcm/rig/latency_report.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>
#include <vector>

#include "nmpcm/metrics/metrics.hpp"

namespace nmpcm::rig {

namespace {

nlohmann::json num(double v) {
  return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr);
}

nlohmann::json pct(const std::vector<double>& v) {
  if (v.empty()) return {{"p50", nullptr}, {"p99", nullptr}, {"max", nullptr}, {"n", 0}};
  return {{"p50", num(metrics::percentile(v, 50))},
          {"p99", num(metrics::percentile(v, 99))},
          {"max", num(metrics::percentile(v, 100))},
          {"n", v.size()}};
}

// Equal-width bins from 0 to the largest value (20 bins).
nlohmann::json histogram(const std::vector<double>& v) {
  constexpr int kBins = 20;
  if (v.empty()) return nullptr;
  const double hi = *std::max_element(v.begin(), v.end());
  double w = hi > 0 ? hi / kBins : 1.0;
  // A round bin width: 1, 2 or 5 x 10^n us.
  const double mag = std::pow(10.0, std::floor(std::log10(w)));
  for (double m : {1.0, 2.0, 5.0, 10.0}) {
    if (m * mag >= w) {
      w = m * mag;
      break;
    }
  }
  std::vector<int> counts(static_cast<size_t>(std::floor(hi / w)) + 1, 0);
  for (double x : v)
    ++counts[std::min(counts.size() - 1, static_cast<size_t>(std::max(0.0, x) / w))];
  return {{"bin_us", w}, {"counts", counts}};
}

std::string fmt(const nlohmann::json& v, const char* f = "%.4g") {
  if (!v.is_number()) return "-";
  char b[64];
  std::snprintf(b, sizeof(b), f, v.get<double>());
  return b;
}

}  // namespace

MissCause miss_cause(const nmpcm_lcm::timing_t& t, double period_us) {
  if (t.host_rx_us <= 0 && t.host_tx_us <= 0) return MissCause::kUnanswered;
  const double solve = std::max(std::isfinite(t.mcu_solve_us) ? t.mcu_solve_us : 0.0,
                                static_cast<double>(t.solve_us));
  return solve >= 0.5 * period_us ? MissCause::kMcu : MissCause::kHost;
}

nlohmann::json miss_attribution(const RunLog& log, double period_us) {
  uint64_t host = 0, mcu = 0, unanswered = 0;
  std::vector<double> up, queue, solve, down, total;
  for (const auto& t : log.timing) {
    if (!(t.deadline_miss || (period_us > 0 && t.solve_us > period_us))) continue;
    switch (miss_cause(t, period_us)) {
      case MissCause::kHost:
        ++host;
        break;
      case MissCause::kMcu:
        ++mcu;
        break;
      case MissCause::kUnanswered:
        ++unanswered;
        continue;
    }
    if (t.clock_valid) {
      up.push_back(t.uplink_us);
      down.push_back(t.downlink_us);
    }
    queue.push_back(t.queue_us);
    solve.push_back(std::max(t.mcu_solve_us, static_cast<double>(t.solve_us)));
    total.push_back(t.total_us);
  }
  const uint64_t split = host + mcu;
  std::string verdict = "none";
  if (split == 0 && unanswered > 0) {
    verdict = "unanswered";
  } else if (split > 0) {
    const double host_share = static_cast<double>(host) / static_cast<double>(split);
    verdict = host_share >= kMissVerdictShare         ? "host"
              : 1.0 - host_share >= kMissVerdictShare ? "mcu"
                                                      : "mixed";
  }
  const auto p50 = [](const std::vector<double>& v) {
    return v.empty() ? nlohmann::json(nullptr) : num(metrics::percentile(v, 50));
  };
  return {{"host", host},
          {"mcu", mcu},
          {"unanswered", unanswered},
          {"verdict", verdict},
          {"rule",
           "a miss is the MCU's when its solve took >= half the control period, else the "
           "host's (uplink + queueing + downlink took the rest: wake-ups, the link)"},
          {"missed_p50_us",
           {{"uplink", p50(up)},
            {"queue", p50(queue)},
            {"solve", p50(solve)},
            {"downlink", p50(down)},
            {"total", p50(total)}}}};
}

void clear_wall_clock_fields(nmpcm_lcm::timing_t* t) {
  t->round_trip_wall_ns = 0;
  t->host_solve_wall_ns = 0;
  t->host_tx_us = 0;
  t->host_rx_us = 0;
  t->clock_valid = 0;
  t->clock_offset_us = 0;
  t->clock_drift_ppm = 0;
  t->uplink_us = 0;
  t->downlink_us = 0;
  t->total_us = 0;
  t->ping_rtt_us = 0;
  t->deadline_miss = 0;
}

RawLinkSplit raw_link_split(const nmpcm_lcm::timing_t& t) {
  // mcu = host + offset + drift * (host - host_tx): offset and drift as recorded at host tx.
  const double d = t.clock_drift_ppm * 1e-6;
  const double tx = static_cast<double>(t.host_tx_us);
  const auto to_host = [&](double mcu_us) {
    return (mcu_us - t.clock_offset_us + d * tx) / (1.0 + d);
  };
  const double mcu_rx_host = to_host(static_cast<double>(t.mcu_rx_us));
  const double mcu_tx_host =
      std::max(to_host(static_cast<double>(t.mcu_tx_us)), mcu_rx_host + t.mcu_solve_us);
  RawLinkSplit r;
  r.uplink_us = mcu_rx_host - tx;
  r.downlink_us = static_cast<double>(t.host_rx_us) - mcu_tx_host;
  return r;
}

nlohmann::json latency_report(const RunLog& log, const nlohmann::json& man) {
  const double period_us = man.value("control_period_s", 0.0) * 1e6;
  const bool realtime = man.value("mode", std::string()) == "realtime";
  std::vector<double> up, queue, solve, down, total, rtt, jitter;
  int misses = 0;
  const nmpcm_lcm::timing_t* prev = nullptr;
  const nmpcm_lcm::timing_t* last_clock = nullptr;  // the last tick with a clock estimate
  size_t clock_ticks = 0, ping_samples = 0, clamped = 0;
  double raw_up_min = 0, raw_down_min = 0;
  for (const auto& t : log.timing) {
    if (t.clock_valid) {
      up.push_back(t.uplink_us);
      down.push_back(t.downlink_us);
      last_clock = &t;
      ++clock_ticks;
      const RawLinkSplit raw = raw_link_split(t);
      if (raw.clamped()) ++clamped;
      raw_up_min = clock_ticks == 1 ? raw.uplink_us : std::min(raw_up_min, raw.uplink_us);
      raw_down_min = clock_ticks == 1 ? raw.downlink_us : std::min(raw_down_min, raw.downlink_us);
    }
    if (std::isfinite(t.ping_rtt_us) && t.ping_rtt_us > 0) ++ping_samples;
    if (std::isfinite(t.queue_us)) queue.push_back(t.queue_us);
    if (std::isfinite(t.mcu_solve_us)) solve.push_back(t.mcu_solve_us);
    if (t.host_rx_us > 0 || t.host_tx_us > 0) total.push_back(t.total_us);
    if (std::isfinite(t.ping_rtt_us) && t.ping_rtt_us > 0) rtt.push_back(t.ping_rtt_us);
    if (t.deadline_miss || (period_us > 0 && t.solve_us > period_us)) ++misses;
    // Interval between consecutive frames (ticks in order, none skipped).
    if (realtime && prev && t.tick == prev->tick + 1 && period_us > 0) {
      jitter.push_back(std::fabs(static_cast<double>(t.host_tx_us - prev->host_tx_us) - period_us));
    }
    prev = &t;
  }
  nlohmann::json j;
  j["rtt_us"] = pct(rtt);
  j["latency_us"] = {{"uplink", pct(up)},
                     {"queue", pct(queue)},
                     {"solve", pct(solve)},
                     {"downlink", pct(down)},
                     {"total", pct(total)}};
  j["period_jitter_us"] = realtime ? pct(jitter) : nlohmann::json(nullptr);
  j["deadline_misses"] = misses;
  j["deadline_definition"] =
      "command later than one control period after its SensorFrame, or solve > period";
  j["deadline_miss_cause"] = miss_attribution(log, period_us);
  j["rt"] =
      man.contains("rt") ? man["rt"] : nlohmann::json({{"sched_fifo", false}, {"mlock", false}});
  if (man.contains("clock_sync")) j["clock_sync"] = man["clock_sync"];
  // The MCU clock as last fitted (Ping/Pong, offset and drift; the in-process MCU's is
  // known): offset at the last tick's host send time, drift, the Ping round trips
  // recorded (timing_t.ping_rtt_us: at most one per tick), the ticks split with it
  // and those where a link delay came out negative and was clamped at 0.
  if (last_clock) {
    j["clock"] = {{"offset_us", num(last_clock->clock_offset_us)},
                  {"drift_ppm", num(last_clock->clock_drift_ppm)},
                  {"samples", ping_samples},
                  {"ticks", clock_ticks},
                  {"clamped", clamped},
                  {"raw_min_us", {{"uplink", num(raw_up_min)}, {"downlink", num(raw_down_min)}}}};
  } else {
    j["clock"] = nullptr;
  }
  j["latency_histograms"] = {{"total", histogram(total)}, {"solve", histogram(solve)}};
  return j;
}

std::string miss_cause_line(const nlohmann::json& tm) {
  if (!tm.contains("deadline_miss_cause") || !tm["deadline_miss_cause"].is_object()) return {};
  const auto& c = tm["deadline_miss_cause"];
  const std::string verdict = c.value("verdict", std::string("none"));
  if (verdict == "none") return {};
  std::ostringstream o;
  o << "Cause of the deadline misses: " << fmt(c["host"], "%.0f") << " the host's (solve < half "
    << "the period; the link and wake-ups took the rest), " << fmt(c["mcu"], "%.0f")
    << " the MCU's (solve >= half the period), " << fmt(c["unanswered"], "%.0f") << " unanswered. ";
  if (verdict == "host") {
    o << "**These misses measure this host, not the MCU**";
    const auto& rt = tm.contains("rt") ? tm["rt"] : nlohmann::json();
    if (rt.contains("wakeup") && rt["wakeup"].is_object() &&
        rt["wakeup"]["latency_us"].is_object()) {
      const auto& w = rt["wakeup"];
      o << " (its wake-up sample at the start: p99 " << fmt(w["latency_us"]["p99"], "%.0f")
        << " us, " << fmt(w["over_interval"]["pct"], "%.2f") << " % of wake-ups later than "
        << fmt(w["interval_us"], "%.0f") << " us)";
    }
    o << "; see docs/link.md, \"How misses are attributed\".";
  } else if (verdict == "mcu") {
    o << "The MCU's solve time is the cause.";
  } else if (verdict == "mixed") {
    o << "Both the host and the MCU's solve time contribute.";
  } else {
    o << "The misses are unanswered frames (no split).";
  }
  return o.str();
}

std::string latency_markdown(const nlohmann::json& r) {
  if (!r.contains("timing") || !r["timing"].contains("latency_us")) return {};
  const auto& tm = r["timing"];
  std::ostringstream o;
  o << "\n## Latency (host tx -> MCU rx -> solve -> MCU tx -> host rx)\n\n"
       "| figure [us] | p50 | p99 | max |\n|---|---|---|---|\n";
  auto row = [&](const char* name, const nlohmann::json& v) {
    if (!v.is_object()) {
      o << "| " << name << " | - | - | - |\n";
      return;
    }
    o << "| " << name << " | " << fmt(v["p50"]) << " | " << fmt(v["p99"]) << " | " << fmt(v["max"])
      << " |\n";
  };
  const auto& l = tm["latency_us"];
  row("uplink", l["uplink"]);
  row("MCU queueing", l["queue"]);
  row("solve (MCU clock)", l["solve"]);
  row("downlink", l["downlink"]);
  row("total (sensor to actuator)", l["total"]);
  row("Ping round trip", tm["rtt_us"]);
  row("period jitter", tm["period_jitter_us"]);
  if (tm.contains("clock") && tm["clock"].is_object()) {
    const auto& c = tm["clock"];
    o << "\nMCU clock (Ping/Pong fit): offset " << fmt(c["offset_us"], "%.1f") << " us, drift "
      << fmt(c["drift_ppm"], "%.1f") << " ppm, " << fmt(c["samples"], "%.0f")
      << " Ping round trips, " << fmt(c["clamped"], "%.0f") << " of " << fmt(c["ticks"], "%.0f")
      << " ticks with a link delay clamped at 0.\n";
  }
  const auto& rt = tm["rt"];
  o << "\nDeadline misses: " << fmt(tm["deadline_misses"], "%.0f")
    << " (command later than one control period after its frame, or solve > period). SCHED_FIFO: "
    << (rt.value("sched_fifo", false) ? "yes" : "no")
    << ", mlockall: " << (rt.value("mlock", false) ? "yes" : "no");
  if (rt.contains("poll") && rt["poll"].is_object())
    o << ", poll: " << rt["poll"].value("mode", std::string("?"));
  if (rt.contains("kworker_boost") && rt["kworker_boost"].is_object()) {
    const auto& kb = rt["kworker_boost"];
    o << ", the pty's kernel workers: " << (kb.value("on", false) ? "raised" : "not raised") << " ("
      << kb.value("why", std::string()) << ")";
  }
  o << ".\n";
  const std::string cause = miss_cause_line(tm);
  if (!cause.empty()) o << "\n" << cause << "\n";
  for (const char* h : {"total", "solve"}) {
    const auto& hist = tm["latency_histograms"][h];
    if (!hist.is_object()) continue;
    const double w = hist["bin_us"].get<double>();
    const auto counts = hist["counts"].get<std::vector<int>>();
    const int top = std::max(1, *std::max_element(counts.begin(), counts.end()));
    o << "\nHistogram of " << h << " latency [us] (bin " << fmt(hist["bin_us"]) << " us):\n\n```\n";
    for (size_t i = 0; i < counts.size(); ++i) {
      char b[64];
      std::snprintf(b, sizeof(b), "%8.0f-%-8.0f %6d ", static_cast<double>(i) * w,
                    static_cast<double>(i + 1) * w, counts[i]);
      o << b << std::string(static_cast<size_t>(counts[i] * 50 / top), '#') << "\n";
    }
    o << "```\n";
  }
  return o.str();
}

}  // namespace nmpcm::rig
