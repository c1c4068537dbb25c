#include "nmpcm/link/clock_sync.hpp"

#include <algorithm>
#include <cmath>

namespace nmpcm::link {

double ClockEstimate::host_to_mcu_us(double host_us) const {
  return host_us + offset_us + drift_ppm * 1e-6 * (host_us - ref_host_us);
}

double ClockEstimate::mcu_to_host_us(double mcu_us) const {
  // Invert mcu = host + off + d (host - ref):  host = (mcu - off + d ref) / (1 + d).
  const double d = drift_ppm * 1e-6;
  return (mcu_us - offset_us + d * ref_host_us) / (1.0 + d);
}

namespace {

struct Point {
  double t_us;       // [us, host] midpoint of the exchange, relative to the first sample
  double offset_us;  // [us] MCU minus host, NTP midpoint estimate
  double rtt_us;     // [us] round trip without the MCU's turnaround
};

}  // namespace

ClockEstimate estimate_clock(const std::vector<PingSample>& samples, double keep_fraction,
                             int n_bins) {
  ClockEstimate est;
  if (samples.empty()) return est;
  keep_fraction = std::clamp(keep_fraction, 0.0, 1.0);
  n_bins = std::max(1, n_bins);
  // Work relative to the first host time: raw microsecond stamps are ~1e12 and their
  // products would lose the sub-microsecond digits in double.
  const double t0 = static_cast<double>(samples.front().host_tx_us);
  std::vector<Point> pts;
  pts.reserve(samples.size());
  for (const PingSample& s : samples) {
    if (s.host_rx_us < s.host_tx_us || s.mcu_tx_us < s.mcu_rx_us) continue;  // torn sample
    const double host_span = static_cast<double>(s.host_rx_us - s.host_tx_us);
    const double mcu_span = static_cast<double>(s.mcu_tx_us - s.mcu_rx_us);
    const double rtt = host_span - mcu_span;
    if (rtt < 0.0) continue;  // clocks this far apart in rate are not a measurement
    // Signed differences computed in double after subtracting t0 from each side.
    const double host_tx = static_cast<double>(s.host_tx_us) - t0;
    const double host_rx = static_cast<double>(s.host_rx_us) - t0;
    const double mcu_rx = static_cast<double>(s.mcu_rx_us) - t0;
    const double mcu_tx = static_cast<double>(s.mcu_tx_us) - t0;
    pts.push_back(
        {0.5 * (host_tx + host_rx), 0.5 * ((mcu_rx - host_tx) + (mcu_tx - host_rx)), rtt});
  }
  if (pts.size() < 2) return est;
  // Queueing only ever adds delay, so the fastest exchanges carry the least asymmetry:
  // keep the fastest in each time bin so the fit still spans the whole window.
  double t_min = pts.front().t_us;
  double t_max = pts.front().t_us;
  for (const Point& p : pts) {
    t_min = std::min(t_min, p.t_us);
    t_max = std::max(t_max, p.t_us);
  }
  const double width = (t_max - t_min) / n_bins;
  std::vector<std::vector<Point>> bins(static_cast<size_t>(n_bins));
  for (const Point& p : pts) {
    int b = width > 0.0 ? static_cast<int>((p.t_us - t_min) / width) : 0;
    b = std::clamp(b, 0, n_bins - 1);
    bins[static_cast<size_t>(b)].push_back(p);
  }
  std::vector<Point> used;
  for (auto& bin : bins) {
    if (bin.empty()) continue;
    std::sort(bin.begin(), bin.end(),
              [](const Point& a, const Point& b) { return a.rtt_us < b.rtt_us; });
    const size_t keep = std::max<size_t>(
        1, static_cast<size_t>(std::ceil(keep_fraction * static_cast<double>(bin.size()))));
    used.insert(used.end(), bin.begin(),
                bin.begin() + static_cast<long>(std::min(keep, bin.size())));
  }
  if (used.size() < 2) return est;
  // Least squares offset = a + b (t - t_mean).
  double t_mean = 0.0;
  double o_mean = 0.0;
  est.min_rtt_us = used.front().rtt_us;
  for (const Point& p : used) {
    t_mean += p.t_us;
    o_mean += p.offset_us;
    est.min_rtt_us = std::min(est.min_rtt_us, p.rtt_us);
  }
  t_mean /= static_cast<double>(used.size());
  o_mean /= static_cast<double>(used.size());
  double stt = 0.0;
  double sto = 0.0;
  for (const Point& p : used) {
    stt += (p.t_us - t_mean) * (p.t_us - t_mean);
    sto += (p.t_us - t_mean) * (p.offset_us - o_mean);
  }
  const double slope = stt > 0.0 ? sto / stt : 0.0;
  est.valid = true;
  est.offset_us = o_mean;
  est.drift_ppm = slope * 1e6;
  est.ref_host_us = t_mean + t0;
  est.samples_used = used.size();
  return est;
}

}  // namespace nmpcm::link
