// Wake-up latency of this machine, measured the way cyclictest does: a thread
// asks to be woken at absolute times one interval apart (clock_nanosleep,
// CLOCK_MONOTONIC, TIMER_ABSTIME) and records how late it actually ran. The
// real-time loop's deadline misses are explained by these stalls
// (docs/performance.md, "Wake-up latency"). `nmpcm-rig wakeup` prints them.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace nmpcm::rig {

struct WakeupOptions {
  int64_t interval_us = 1000;  // [us] one wake-up per interval
  double duration_s = 10.0;    // [s] measured wall time
  int64_t spin_us = 0;         // [us] > 0: sleep until spin_us before each target, then busy-wait
                               //       (the real-time loop's way); the latency is then the residual
  bool rt_priority = true;     // try SCHED_FIFO (priority 40) and mlockall, as the real-time loop
  int cpu = -1;                // >= 0: pin the measuring thread to this CPU
};

// Equal-ratio bins of wake-up latency [us]: upper edges 5, 10, 20, 50, 100, 200,
// 500, 1000, 2000, 5000, 10000, 20000, 50000, 100000, then everything above.
std::vector<double> wakeup_bin_edges_us();

// Counts of `latencies_us` per bin of wakeup_bin_edges_us() (size edges + 1).
std::vector<uint64_t> wakeup_histogram(const std::vector<double>& latencies_us);

struct WakeupResult {
  std::vector<double> latency_us;  // [us] per wake-up: actual - requested time (>= 0)
  int64_t overruns = 0;            // wake-ups later than one whole interval (the next one was due)
  bool sched_fifo = false;
  bool mlock = false;
  std::string notes;  // why SCHED_FIFO / mlockall were not in effect
  double load_before[3] = {0, 0, 0}, load_after[3] = {0, 0, 0};  // /proc/loadavg
};

// Runs the measurement in the calling thread (restores its scheduling after).
WakeupResult measure_wakeup(const WakeupOptions& options);

// {interval_us, duration_s, spin_us, samples, sched_fifo, mlock, notes, cpu,
//  loadavg_before/after, latency_us {p50, p90, p99, p999, max, mean},
//  over_interval (count and % later than one interval), over_half_interval,
//  histogram {edges_us, counts}}.
nlohmann::json wakeup_json(const WakeupOptions& options, const WakeupResult& result);

// The same as a human-readable text block with a bar histogram.
std::string wakeup_text(const nlohmann::json& j);

}  // namespace nmpcm::rig
