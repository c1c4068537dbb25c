#include "nmpcm/rig/timing.hpp"

#include <sched.h>
#include <time.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "nmpcm/metrics/metrics.hpp"
#include "nmpcm/rig/realtime.hpp"

namespace nmpcm::rig {

namespace {

int64_t now_ns() {
  timespec ts{};
  ::clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1000000000 + ts.tv_nsec;
}

void sleep_until_ns(int64_t t_ns) {
  timespec ts{};
  ts.tv_sec = static_cast<time_t>(t_ns / 1000000000);
  ts.tv_nsec = static_cast<long>(t_ns % 1000000000);
  while (::clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) != 0) {
  }
}

void read_loadavg(double out[3]) {
  std::ifstream f("/proc/loadavg");
  f >> out[0] >> out[1] >> out[2];
}

}  // namespace

std::vector<double> wakeup_bin_edges_us() {
  return {5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000, 10000, 20000, 50000, 100000};
}

std::vector<uint64_t> wakeup_histogram(const std::vector<double>& latencies_us) {
  const std::vector<double> edges = wakeup_bin_edges_us();
  std::vector<uint64_t> counts(edges.size() + 1, 0);
  for (double v : latencies_us) {
    const auto it = std::lower_bound(edges.begin(), edges.end(), v);
    ++counts[static_cast<size_t>(it - edges.begin())];
  }
  return counts;
}

WakeupResult measure_wakeup(const WakeupOptions& o) {
  WakeupResult r;
  read_loadavg(r.load_before);
  const int64_t interval_ns = std::max<int64_t>(1, o.interval_us) * 1000;
  const auto n =
      static_cast<size_t>(std::max(1.0, o.duration_s * 1e6 / static_cast<double>(o.interval_us)));
  r.latency_us.reserve(n);
  cpu_set_t old_mask;
  const bool have_mask = ::sched_getaffinity(0, sizeof(old_mask), &old_mask) == 0;
  if (o.cpu >= 0) {
    cpu_set_t m;
    CPU_ZERO(&m);
    CPU_SET(o.cpu, &m);
    if (::sched_setaffinity(0, sizeof(m), &m) != 0)
      r.notes += "pinning to CPU " + std::to_string(o.cpu) + " failed; ";
  }
  {
    RealtimeGuard guard(o.rt_priority, RealtimeGuard::kNoChild);
    r.sched_fifo = guard.sched_fifo();
    r.mlock = guard.mlock();
    r.notes += guard.notes();
    const int64_t spin_ns = std::max<int64_t>(0, o.spin_us) * 1000;
    int64_t target = now_ns() + interval_ns;
    for (size_t i = 0; i < n; ++i) {
      sleep_until_ns(target - spin_ns);
      int64_t t = now_ns();
      while (t < target) t = now_ns();
      const int64_t late = t - target;
      r.latency_us.push_back(static_cast<double>(late) * 1e-3);
      if (late > interval_ns) ++r.overruns;
      // The next target stays on the grid (a late wake-up does not shift the rest).
      target += interval_ns;
      while (target < t) target += interval_ns;
    }
  }
  if (have_mask && o.cpu >= 0) ::sched_setaffinity(0, sizeof(old_mask), &old_mask);
  read_loadavg(r.load_after);
  return r;
}

nlohmann::json wakeup_json(const WakeupOptions& o, const WakeupResult& r) {
  nlohmann::json j;
  j["interval_us"] = o.interval_us;
  j["duration_s"] = o.duration_s;
  j["spin_us"] = o.spin_us;
  j["cpu"] = o.cpu;
  j["samples"] = r.latency_us.size();
  j["sched_fifo"] = r.sched_fifo;
  j["mlock"] = r.mlock;
  j["notes"] = r.notes;
  j["loadavg_before"] = {r.load_before[0], r.load_before[1], r.load_before[2]};
  j["loadavg_after"] = {r.load_after[0], r.load_after[1], r.load_after[2]};
  const auto& v = r.latency_us;
  if (v.empty()) {
    j["latency_us"] = nullptr;
  } else {
    double mean = 0;
    for (double x : v) mean += x;
    mean /= static_cast<double>(v.size());
    j["latency_us"] = {{"p50", metrics::percentile(v, 50)},  {"p90", metrics::percentile(v, 90)},
                       {"p99", metrics::percentile(v, 99)},  {"p999", metrics::percentile(v, 99.9)},
                       {"max", metrics::percentile(v, 100)}, {"mean", mean}};
  }
  const double interval = static_cast<double>(o.interval_us);
  const auto over = [&](double lim) {
    return static_cast<uint64_t>(
        std::count_if(v.begin(), v.end(), [&](double x) { return x > lim; }));
  };
  const double n = std::max<double>(1.0, static_cast<double>(v.size()));
  j["over_interval"] = {{"count", over(interval)},
                        {"pct", 100.0 * static_cast<double>(over(interval)) / n}};
  j["over_half_interval"] = {{"count", over(0.5 * interval)},
                             {"pct", 100.0 * static_cast<double>(over(0.5 * interval)) / n}};
  j["histogram"] = {{"edges_us", wakeup_bin_edges_us()}, {"counts", wakeup_histogram(v)}};
  return j;
}

std::string wakeup_text(const nlohmann::json& j) {
  std::ostringstream o;
  char b[256];
  std::snprintf(
      b, sizeof(b),
      "wake-up latency: %zu wake-ups every %lld us (spin %lld us), SCHED_FIFO %s, mlockall %s, "
      "load %.2f -> %.2f\n",
      j["samples"].get<size_t>(), static_cast<long long>(j["interval_us"].get<int64_t>()),
      static_cast<long long>(j["spin_us"].get<int64_t>()),
      j["sched_fifo"].get<bool>() ? "yes" : "no", j["mlock"].get<bool>() ? "yes" : "no",
      j["loadavg_before"][0].get<double>(), j["loadavg_after"][0].get<double>());
  o << b;
  if (!j["notes"].get<std::string>().empty())
    o << "  notes: " << j["notes"].get<std::string>() << "\n";
  if (j["latency_us"].is_object()) {
    const auto& l = j["latency_us"];
    std::snprintf(b, sizeof(b),
                  "  latency [us]: p50 %.1f, p90 %.1f, p99 %.1f, p99.9 %.1f, max %.1f, mean %.1f\n",
                  l["p50"].get<double>(), l["p90"].get<double>(), l["p99"].get<double>(),
                  l["p999"].get<double>(), l["max"].get<double>(), l["mean"].get<double>());
    o << b;
  }
  std::snprintf(b, sizeof(b),
                "  later than one interval: %llu (%.3f %%), than half: %llu (%.3f %%)\n",
                static_cast<unsigned long long>(j["over_interval"]["count"].get<uint64_t>()),
                j["over_interval"]["pct"].get<double>(),
                static_cast<unsigned long long>(j["over_half_interval"]["count"].get<uint64_t>()),
                j["over_half_interval"]["pct"].get<double>());
  o << b;
  const auto edges = j["histogram"]["edges_us"].get<std::vector<double>>();
  const auto counts = j["histogram"]["counts"].get<std::vector<uint64_t>>();
  const uint64_t top = std::max<uint64_t>(1, *std::max_element(counts.begin(), counts.end()));
  for (size_t i = 0; i < counts.size(); ++i) {
    const double lo = i == 0 ? 0.0 : edges[i - 1];
    char range[64];
    if (i < edges.size()) {
      std::snprintf(range, sizeof(range), "%8.0f - %-8.0f", lo, edges[i]);
    } else {
      std::snprintf(range, sizeof(range), "%8.0f - inf     ", lo);
    }
    // Bars on a log scale so a handful of stalls is still visible next to the bulk.
    const int bar = counts[i] == 0
                        ? 0
                        : 1 + static_cast<int>(39.0 * std::log10(static_cast<double>(counts[i])) /
                                               std::max(1.0, std::log10(static_cast<double>(top))));
    std::snprintf(b, sizeof(b), "  %s %9llu %s\n", range,
                  static_cast<unsigned long long>(counts[i]),
                  std::string(static_cast<size_t>(bar), '#').c_str());
    o << b;
  }
  return o.str();
}

}  // namespace nmpcm::rig
