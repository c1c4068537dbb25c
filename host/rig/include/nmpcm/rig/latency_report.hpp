// The latency part of report.json and report.md (docs/rig.md, "Real-time mode and
// latency"), computed from a log's timing_t events and manifest only.
#pragma once

#include <cstdint>
#include <string>

#include <nlohmann/json.hpp>

#include "nmpcm/rig/recorder.hpp"

namespace nmpcm::rig {

// Keys added to report.json "timing": rtt_us (Ping/Pong round trips without the
// MCU's turnaround) and latency_us.{uplink, queue, solve, downlink, total}, each
// {p50, p99, max}; period_jitter_us {p50, p99, max} of |SensorFrame interval -
// control period| (realtime mode; null in lockstep, where nothing is paced);
// deadline_misses: ticks whose command arrived more than one control period after
// its SensorFrame was written (after the next frame was due) or whose solve took
// longer than the period; rt {sched_fifo, mlock} from the manifest; histograms of
// total and solve latency (bin width and counts) for report.md; clock {offset_us,
// drift_ppm, samples, ticks, clamped: ticks whose raw split (raw_link_split) had a
// negative link delay, raw_min_us {uplink, downlink}: the most negative raw delays}.
nlohmann::json latency_report(const RunLog& log, const nlohmann::json& manifest);

// The link delays of a tick as the clock estimate gives them, before the latency
// account clamps a negative one at 0 (LatencyAccount::derive): the MCU's receive
// and send times mapped to the host clock by the tick's recorded offset and drift
// (the send no earlier than receive + solve, as derive() has it). A negative part
// means the estimate's error exceeded that link delay on this tick.
struct RawLinkSplit {
  double uplink_us = 0;    // [us] MCU rx (host clock) - host tx
  double downlink_us = 0;  // [us] host rx - MCU tx (host clock)
  bool clamped() const { return uplink_us < 0 || downlink_us < 0; }
};
// Only for ticks with clock_valid.
RawLinkSplit raw_link_split(const nmpcm_lcm::timing_t& t);

// Who a deadline miss comes from (docs/link.md, "How misses are attributed"): the MCU
// when its solve (max of the MCU clock's and the cycle counter's) took at least half the
// control period, else the host (uplink, queueing and downlink, i.e. wake-ups and the
// link, took more than half); kUnanswered: no answer (held, or never came).
enum class MissCause : uint8_t { kHost, kMcu, kUnanswered };
MissCause miss_cause(const nmpcm_lcm::timing_t& t, double period_us);
// The share of the classified misses one cause needs to be the verdict.
inline constexpr double kMissVerdictShare = 0.75;
// report.json timing.deadline_miss_cause: {host, mcu, unanswered, verdict ("none" |
// "host" | "mcu" | "mixed" | "unanswered"), rule, missed_p50_us {uplink, queue, solve,
// downlink, total} over the missed ticks}, counting the ticks latency_report counts.
nlohmann::json miss_attribution(const RunLog& log, double period_us);
// The report's line on it ("" without misses), from report.json "timing".
std::string miss_cause_line(const nlohmann::json& timing);

// report.md section for the keys above: a table and text histograms.
std::string latency_markdown(const nlohmann::json& report);

// Clears the timing_t fields that come from the host's wall clock (and so differ
// between two equal lockstep runs): replay's log comparison ignores them.
void clear_wall_clock_fields(nmpcm_lcm::timing_t* t);

}  // namespace nmpcm::rig
