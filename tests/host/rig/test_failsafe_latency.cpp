// Failsafe latency after link loss, in MCU time (docs/reliability.md): the time
// from the last valid SensorFrame to the safe motor command. On the emulated MCU
// the clock is virtual, so the figures are exact and the bound can be asserted
// (this is not a timed test); over the pty the MCU's clock is the host's, so only
// what does not depend on the host's speed is asserted (never before the timeout).
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>

#include "nmpcm/rig/failsafe_latency.hpp"

using namespace nmpcm::rig;

namespace {

FailsafeLatencyOptions opts(const std::string& mcu, int trials, int64_t probe_us) {
  FailsafeLatencyOptions o;
  o.mcu = mcu;
  o.trials = trials;
  o.probe_us = probe_us;
#ifdef NMPCM_MCU_HOST_EXE
  o.link.firmware_host_exe = NMPCM_MCU_HOST_EXE;
#endif
  return o;
}

void expect_never_early(const FailsafeLatencyResult& r) {
  const double t_us = r.sensor_timeout_ms * 1000.0;
  ASSERT_EQ(r.latency_us.size(), r.not_yet_us.size());
  for (size_t i = 0; i < r.latency_us.size(); ++i) {
    EXPECT_GE(r.latency_us[i], t_us) << "trial " << i;  // safe only once the timeout passed
    EXPECT_LT(r.not_yet_us[i], t_us) << "trial " << i;  // and still armed before it
  }
}

}  // namespace

TEST(FailsafeLatency, EmulatedSafeCommandWithinOneMainLoopPeriodOfTheTimeout) {
  const FailsafeLatencyOptions o = opts("emulated", 20, 100);
  const FailsafeLatencyResult r = measure_failsafe_latency(o);
  std::printf("%s", failsafe_latency_text(r).c_str());
  ASSERT_EQ(r.latency_us.size(), 20u);
  EXPECT_TRUE(r.virtual_clock);
  EXPECT_EQ(r.sensor_timeout_ms, 50);
  expect_never_early(r);
  // The firmware's default timeout is 50 ms: the safe command comes at the first
  // main-loop pass (here every 100 us of MCU time) at or after it.
  EXPECT_LE(r.max_us, 50'000.0 + 100.0);
  EXPECT_LE(r.p99_us, 50'000.0 + 100.0);
  // The same seed: the same figures (virtual clock).
  EXPECT_EQ(measure_failsafe_latency(o).latency_us, r.latency_us);
}

TEST(FailsafeLatency, EmulatedP99WithinFiftyMillisecondsWithATimeoutBelowIt) {
  FailsafeLatencyOptions o = opts("emulated", 20, 250);
  o.sensor_timeout_ms = 49;  // Config.sensor_timeout_ms: leaves a 1 ms margin for the main loop
  const FailsafeLatencyResult r = measure_failsafe_latency(o);
  std::printf("%s", failsafe_latency_text(r).c_str());
  EXPECT_EQ(r.sensor_timeout_ms, 49);
  expect_never_early(r);
  EXPECT_LE(r.p99_us, 50'000.0);
  EXPECT_LE(r.max_us, 49'000.0 + 250.0);
}

TEST(FailsafeLatency, PtyFailsafeNeverBeforeTheTimeout) {
#ifndef NMPCM_MCU_HOST_EXE
  GTEST_SKIP() << "nmpcm-mcu-host not built";
#endif
  const FailsafeLatencyResult r = measure_failsafe_latency(opts("pty", 5, 250));
  std::printf("%s", failsafe_latency_text(r).c_str());
  ASSERT_EQ(r.latency_us.size(), 5u);
  EXPECT_FALSE(r.virtual_clock);
  expect_never_early(r);
}
