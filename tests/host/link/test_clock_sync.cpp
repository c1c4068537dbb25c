// Clock-offset estimator against a simulated MCU clock that is offset and drifts, over a
// link whose two directions have random (queueing) delays.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "nmpcm/link/clock_sync.hpp"

namespace nmpcm::link {
namespace {

// A simulated MCU clock: mcu = offset + (1 + drift) * host.
struct DriftingClock {
  double offset_us;
  double drift_ppm;
  uint64_t at(double host_us) const {
    return static_cast<uint64_t>(std::llround(offset_us + (1.0 + drift_ppm * 1e-6) * host_us));
  }
};

// n Ping/Pong exchanges every period_us starting at host time t0_us; each direction has a
// base delay plus an exponential queueing delay (mean queue_us), the MCU turns around in
// 5..25 us.
std::vector<PingSample> simulate(const DriftingClock& mcu, int n, double t0_us, double period_us,
                                 double base_us, double queue_us, uint32_t seed) {
  std::mt19937 rng(seed);
  std::exponential_distribution<double> queue(1.0 / queue_us);
  std::uniform_real_distribution<double> turnaround(5.0, 25.0);
  std::vector<PingSample> out;
  for (int i = 0; i < n; ++i) {
    const double tx = t0_us + i * period_us;
    const double rx_mcu = tx + base_us + queue(rng);
    const double tx_mcu = rx_mcu + turnaround(rng);
    const double rx = tx_mcu + base_us + queue(rng);
    PingSample s;
    s.host_tx_us = static_cast<uint64_t>(std::llround(tx));
    s.mcu_rx_us = mcu.at(rx_mcu);
    s.mcu_tx_us = mcu.at(tx_mcu);
    s.host_rx_us = static_cast<uint64_t>(std::llround(rx));
    out.push_back(s);
  }
  return out;
}

TEST(ClockSync, RecoversOffsetAndDriftOfADriftingClock) {
  // Host clock at ~11.6 days (large stamps); MCU booted "later": negative offset.
  const double t0 = 1.0e12;
  const DriftingClock mcu{-9.99e11 + 123456.0, 35.0};
  const auto samples = simulate(mcu, 2000, t0, 5000.0, 80.0, 300.0, 7);  // 10 s of pings
  const ClockEstimate est = estimate_clock(samples);
  ASSERT_TRUE(est.valid);
  EXPECT_NEAR(est.drift_ppm, 35.0, 1.0);
  // Every host time in the window maps to the true MCU time within a few microseconds
  // (the queueing delays are 300 us on average: the fit keeps the fast exchanges).
  double worst = 0.0;
  for (double h = t0; h <= t0 + 10e6; h += 0.5e6) {
    worst = std::max(worst, std::abs(est.host_to_mcu_us(h) - static_cast<double>(mcu.at(h))));
  }
  EXPECT_LT(worst, 20.0);
  // The inverse maps back.
  const double h = t0 + 3.3e6;
  EXPECT_NEAR(est.mcu_to_host_us(est.host_to_mcu_us(h)), h, 1e-3);
  EXPECT_GE(est.min_rtt_us, 160.0);  // two base delays at least
  EXPECT_LT(est.min_rtt_us, 200.0);
  EXPECT_GE(est.samples_used, 8u * 2u);
  EXPECT_LT(est.samples_used, samples.size());
}

// QEMU's -icount clock: the firmware's microseconds run at ~0.3x the host's (drift
// -70 %). 4 s of Pings every 20 ms with jittered (exponential) delays each way.
TEST(ClockSync, RecoversAnEmulatorClockRunningAtAThirdOfTheHostRate) {
  const double t0 = 5.0e9;
  const DriftingClock mcu{-1.0e9 + 777.0, -700000.0};
  const auto samples = simulate(mcu, 200, t0, 20000.0, 60.0, 200.0, 11);
  const ClockEstimate est = estimate_clock(samples, 0.25, 4);
  ASSERT_TRUE(est.valid);
  EXPECT_NEAR(est.drift_ppm, -700000.0, 50.0);
  double worst_mcu = 0.0, worst_host = 0.0;
  for (double h = t0; h <= t0 + 4e6; h += 0.25e6) {
    worst_mcu =
        std::max(worst_mcu, std::abs(est.host_to_mcu_us(h) - static_cast<double>(mcu.at(h))));
    worst_host =
        std::max(worst_host, std::abs(est.mcu_to_host_us(static_cast<double>(mcu.at(h))) - h));
  }
  EXPECT_LT(worst_mcu, 15.0);   // [us, MCU]
  EXPECT_LT(worst_host, 50.0);  // [us, host]: an MCU microsecond is 3.3 host microseconds
}

TEST(ClockSync, NegativeDriftAndSymmetricDelaysGiveTheExactOffset) {
  const DriftingClock mcu{5000.0, -120.0};
  // Zero queueing spread would make every sample exact; a tiny one keeps rounding only.
  const auto samples = simulate(mcu, 400, 0.0, 10000.0, 50.0, 0.01, 3);
  const ClockEstimate est = estimate_clock(samples, 1.0);
  ASSERT_TRUE(est.valid);
  EXPECT_NEAR(est.drift_ppm, -120.0, 0.5);
  EXPECT_NEAR(est.host_to_mcu_us(2.0e6), static_cast<double>(mcu.at(2.0e6)), 2.0);
}

TEST(ClockSync, FastestExchangesBeatAPlainAverage) {
  const DriftingClock mcu{1.0e6, 0.0};
  // Uplink queueing only (asymmetric): the midpoint estimate of slow samples is biased.
  std::mt19937 rng(11);
  std::exponential_distribution<double> queue(1.0 / 2000.0);
  std::vector<PingSample> samples;
  for (int i = 0; i < 1000; ++i) {
    const double tx = i * 1000.0;
    const double rx_mcu = tx + 100.0 + queue(rng);
    const double rx = rx_mcu + 10.0 + 100.0;
    samples.push_back({static_cast<uint64_t>(tx), mcu.at(rx_mcu), mcu.at(rx_mcu + 10.0),
                       static_cast<uint64_t>(rx)});
  }
  const ClockEstimate all = estimate_clock(samples, 1.0, 1);
  const ClockEstimate fast = estimate_clock(samples, 0.05, 8);
  ASSERT_TRUE(all.valid && fast.valid);
  const double truth = static_cast<double>(mcu.at(500000.0));
  const double err_all = std::abs(all.host_to_mcu_us(500000.0) - truth);
  const double err_fast = std::abs(fast.host_to_mcu_us(500000.0) - truth);
  EXPECT_GT(err_all, 500.0);  // half the mean asymmetry, roughly
  EXPECT_LT(err_fast, 100.0);
}

TEST(ClockSync, TooFewOrTornSamplesAreNotAnEstimate) {
  EXPECT_FALSE(estimate_clock({}).valid);
  EXPECT_FALSE(estimate_clock({{100, 200, 210, 300}}).valid);
  // Host receive before host send, MCU send before MCU receive: both ignored.
  const std::vector<PingSample> torn = {
      {100, 200, 210, 300}, {500, 600, 590, 700}, {900, 1000, 1010, 800}};
  EXPECT_FALSE(estimate_clock(torn).valid);
}

}  // namespace
}  // namespace nmpcm::link
