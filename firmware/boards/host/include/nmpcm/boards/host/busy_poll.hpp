// Busy polling on the host boards (docs/link.md, "Poll modes"): in real-time mode a
// process that sleeps until its link has bytes is woken late when its CPU was idle (a
// halted virtual CPU, a laptop core in a deep idle state), and every tick waits on two
// such wake-ups (the MCU's for the frame, the rig's for the answer). In busy mode the
// process spins on non-blocking reads while a tick is due instead. This header has the
// pieces both sides share: the pause instruction of the spin and the MCU's plan of
// when to spin.
#pragma once

#include <cstdint>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#endif

namespace nmpcm::boards::host {

/// One iteration of a spin-wait: the CPU's pause hint (x86 `pause`, Arm `yield`),
/// never a system call (sched_yield would hand a SCHED_FIFO CPU to nobody else anyway).
inline void cpu_relax() {
#if defined(__x86_64__) || defined(__i386__)
  _mm_pause();
#elif defined(__aarch64__) || defined(__arm__)
  __asm__ __volatile__("yield");
#endif
}

/// nmpcm-mcu-host --poll busy: the main loop spins from busy_lead_us() before the next
/// frame is due (the last valid SensorFrame + the control period) until busy_bound_us()
/// after it, and sleeps (ppoll) the rest of the period. The spin is bounded so that the
/// CPU is free most of the period for others: the kernel worker that moves a pty's
/// bytes is a normal-priority thread, and a SCHED_FIFO spinner would starve it.
inline constexpr uint64_t kBusyLeadMaxUs = 250;
inline constexpr uint64_t kBusyBoundMaxUs = 1000;
inline uint64_t busy_lead_us(uint64_t period_us) {
  return period_us / 4 < kBusyLeadMaxUs ? period_us / 4 : kBusyLeadMaxUs;
}
inline uint64_t busy_bound_us(uint64_t period_us) {
  return period_us / 2 < kBusyBoundMaxUs ? period_us / 2 : kBusyBoundMaxUs;
}

/// What the busy main loop does now: spin until `until_us` (or until a frame arrives), or
/// sleep until `until_us` (or until bytes arrive). until_us is an MCU time [us].
struct BusyPollPlan {
  bool spin = false;
  uint64_t until_us = 0;
};

/// The plan at now_us for an App that is `armed`, whose last valid SensorFrame arrived
/// at last_sensor_us and whose control period is period_us. Not armed or no period:
/// sleep for sleep_us (the sleep mode's loop period); past the bound (the rig stopped
/// sending, or stalled): the same.
inline BusyPollPlan busy_poll_plan(uint64_t now_us, bool armed, uint64_t last_sensor_us,
                                   uint64_t period_us, uint64_t sleep_us) {
  if (!armed || period_us == 0) return {false, now_us + sleep_us};
  const uint64_t due = last_sensor_us + period_us;
  const uint64_t from = due - busy_lead_us(period_us);
  const uint64_t end = due + busy_bound_us(period_us);
  if (now_us < from) return {false, from};
  if (now_us < end) return {true, end};
  return {false, now_us + sleep_us};
}

}  // namespace nmpcm::boards::host
