#include "nmpcm/link/clock_sync.hpp"

namespace nmpcm::link {

double ClockEstimate::host_to_mcu_us(double host_us) const {
  return host_us + offset_us + drift_ppm * 1e-6 * (host_us - ref_host_us);
}

double ClockEstimate::mcu_to_host_us(double mcu_us) const {
  // Invert mcu = host + off + d*(host - ref)  =>  host = (mcu - off + d*ref) / (1 + d).
  const double d = drift_ppm * 1e-6;
  return (mcu_us - offset_us + d * ref_host_us) / (1.0 + d);
}

ClockEstimate estimate_clock(const std::vector<PingSample>& /*samples*/, double /*keep_fraction*/,
                             int /*n_bins*/) {
  return ClockEstimate{};
}

}  // namespace nmpcm::link
