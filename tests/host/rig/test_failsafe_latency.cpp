// Failsafe latency after link loss, in MCU time (docs/reliability.md): the time
// from the last valid SensorFrame to the safe motor command, as the firmware measures
// and reports it in Status (failsafe_us - last_sensor_us), bracketed by the rig's probes.
// On the emulated MCU the clock is virtual and EmulatedMcu runs the App at its deadline,
// so the figures are exact and the bound is asserted (this is not a timed test); over the
// pty the MCU's clock is the host's, so only what does not depend on the host's speed is
// asserted (never earlier than the board's margin before the timeout, figures consistent).
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>

#include "nmpcm/boards/host/emulated_mcu.hpp"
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

// Every trial: the MCU's latch no earlier than margin_us before the timeout, the probe
// before the safe one received before the latch, the safe one sent at or after it.
void expect_consistent(const FailsafeLatencyResult& r, double margin_us) {
  const double t_us = r.sensor_timeout_ms * 1000.0;
  ASSERT_EQ(r.latency_us.size(), r.not_yet_us.size());
  ASSERT_EQ(r.latency_us.size(), r.probe_safe_us.size());
  for (size_t i = 0; i < r.latency_us.size(); ++i) {
    EXPECT_GE(r.latency_us[i], t_us - margin_us) << "trial " << i;
    EXPECT_LT(r.not_yet_us[i], r.latency_us[i]) << "trial " << i;
    EXPECT_GE(r.probe_safe_us[i], r.latency_us[i]) << "trial " << i;
  }
}

}  // namespace

TEST(FailsafeLatency, EmulatedSafeCommandExactlyAtTheTimeout) {
  const FailsafeLatencyOptions o = opts("emulated", 20, 100);
  const FailsafeLatencyResult r = measure_failsafe_latency(o);
  std::printf("%s", failsafe_latency_text(r).c_str());
  ASSERT_EQ(r.latency_us.size(), 20u);
  EXPECT_TRUE(r.virtual_clock);
  EXPECT_EQ(r.sensor_timeout_ms, 50);
  expect_consistent(r, nmpcm::boards::host::kEmulatedServiceBoundUs);
  // The firmware's default timeout is 50 ms and the emulated board's loop runs at the
  // App's deadline: the motors are safe at 50 ms of MCU time, the first probe after it
  // (every 100 us here) sees it.
  for (double l : r.latency_us) EXPECT_EQ(l, 50'000.0);
  EXPECT_LE(r.p99_us, 50'000.0);
  EXPECT_LE(r.probe_safe_max_us, 50'000.0 + 100.0);
  // The same seed: the same figures (virtual clock).
  const FailsafeLatencyResult again = measure_failsafe_latency(o);
  EXPECT_EQ(again.latency_us, r.latency_us);
  EXPECT_EQ(again.probe_safe_us, r.probe_safe_us);
}

TEST(FailsafeLatency, EmulatedConfiguredTimeoutIsTheBound) {
  FailsafeLatencyOptions o = opts("emulated", 20, 250);
  o.sensor_timeout_ms = 45;  // Config.sensor_timeout_ms
  const FailsafeLatencyResult r = measure_failsafe_latency(o);
  std::printf("%s", failsafe_latency_text(r).c_str());
  EXPECT_EQ(r.sensor_timeout_ms, 45);
  expect_consistent(r, 0);
  EXPECT_EQ(r.min_us, 45'000.0);
  EXPECT_EQ(r.max_us, 45'000.0);
  EXPECT_LE(r.probe_safe_max_us, 45'000.0 + 250.0);
}

TEST(FailsafeLatency, PtyFailsafeNeverBeforeTheMarginAndReportedConsistently) {
#ifndef NMPCM_MCU_HOST_EXE
  GTEST_SKIP() << "nmpcm-mcu-host not built";
#endif
  const FailsafeLatencyResult r = measure_failsafe_latency(opts("pty", 5, 250));
  std::printf("%s", failsafe_latency_text(r).c_str());
  ASSERT_EQ(r.latency_us.size(), 5u);
  EXPECT_FALSE(r.virtual_clock);
  // nmpcm-mcu-host latches up to its margin (4 ms) before the timeout (the upper side
  // depends on the host's scheduling: the fake-clock tests in tests/firmware assert it).
  expect_consistent(r, nmpcm::boards::host::kMcuHostServiceBoundUs);
}
