// Host <-> MCU clock offset from Ping/Pong exchanges, for the latency accounting.
// A pure function over samples: no I/O, no clocks read here.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace nmpcm::link {

// One Ping/Pong round trip, all times in microseconds of their own clock.
struct PingSample {
  uint64_t host_tx_us = 0;  // [us, host] Ping sent
  uint64_t mcu_rx_us = 0;   // [us, MCU] Ping decoded
  uint64_t mcu_tx_us = 0;   // [us, MCU] Pong handed to the link
  uint64_t host_rx_us = 0;  // [us, host] Pong received
};

// mcu_time ~= host_time + offset_us + drift_ppm * 1e-6 * (host_time - ref_host_us).
struct ClockEstimate {
  bool valid = false;        // false with fewer than 2 usable samples
  double offset_us = 0.0;    // [us] MCU minus host clock at ref_host_us
  double drift_ppm = 0.0;    // [ppm] MCU clock rate minus host clock rate
  double ref_host_us = 0.0;  // [us, host] reference time of offset_us
  double min_rtt_us = 0.0;   // [us] smallest round trip minus MCU turnaround seen
  size_t samples_used = 0;   // [-] samples in the fit
  // MCU time [us] corresponding to a host time [us].
  double host_to_mcu_us(double host_us) const;
  // Host time [us] corresponding to an MCU time [us].
  double mcu_to_host_us(double mcu_us) const;
};

// Fits offset and drift by least squares over the samples with the smallest round trips
// (the fraction `keep_fraction` of them, at least 2, in each of `n_bins` time bins so the
// fit spans the whole window). Each sample's offset is the NTP midpoint estimate
// ((mcu_rx - host_tx) + (mcu_tx - host_rx)) / 2, exact when the two path delays are equal.
ClockEstimate estimate_clock(const std::vector<PingSample>& samples, double keep_fraction = 0.25,
                             int n_bins = 8);

}  // namespace nmpcm::link
