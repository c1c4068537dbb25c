// Time base: CMSDK APB timer 0 free-running at the 25 MHz peripheral clock,
// extended in software to 64 bits; SysTick at 1 kHz wakes the main loop and
// keeps the extension fresh (the 32-bit timer wraps every 171.8 s).
//
// Why not SysTick alone: QEMU updates SysTick's pending bit only when its
// timer callback runs, which can be after the counter has already reloaded,
// so "periods * reload + counter" can step backwards for a moment. A single
// 32-bit counter whose wrap is detected from its own value cannot.
#include <cstdint>

#include "nmpcm/boards/qemu_m7/bsp.hpp"

namespace nmpcm::boards::qemu_m7 {
namespace {

struct SysTickRegs {
  volatile uint32_t csr;  // control and status
  volatile uint32_t rvr;  // reload value
  volatile uint32_t cvr;  // current value (counts down)
  volatile uint32_t calib;
};
SysTickRegs* systick() {
  return reinterpret_cast<SysTickRegs*>(0xE000E010u);
}
constexpr uint32_t kCsrEnable = 1u << 0, kCsrTickInt = 1u << 1, kCsrProcessorClock = 1u << 2;

// CMSDK APB timer (ARM DDI 0479): a 32-bit down counter.
struct TimerRegs {
  volatile uint32_t ctrl;  // bit 0 enable, bit 3 interrupt enable
  volatile uint32_t value;
  volatile uint32_t reload;
  volatile uint32_t intstatus;
};
TimerRegs* timer0() {
  return reinterpret_cast<TimerRegs*>(0x40000000u);
}

uint32_t g_last_up = 0;  // last 32-bit up-count seen
uint32_t g_wraps = 0;    // 32-bit wraps seen

}  // namespace

void timing_init() {
  timer0()->ctrl = 0;
  timer0()->reload = 0xFFFFFFFFu;
  timer0()->value = 0xFFFFFFFFu;
  g_last_up = 0;
  g_wraps = 0;
  timer0()->ctrl = 1u;  // enable, no interrupt
  systick()->csr = 0;
  systick()->rvr = kSysTickHz / kTickIrqHz - 1u;
  systick()->cvr = 0;
  systick()->csr = kCsrEnable | kCsrTickInt | kCsrProcessorClock;
}

uint64_t ticks() {
  uint32_t primask;
  __asm volatile("mrs %0, primask\n cpsid i" : "=r"(primask)::"memory");
  const uint32_t up = ~timer0()->value;
  if (up < g_last_up) ++g_wraps;
  g_last_up = up;
  const uint64_t t = (static_cast<uint64_t>(g_wraps) << 32) | up;
  __asm volatile("msr primask, %0" ::"r"(primask) : "memory");
  return t;
}

uint64_t now_us() {
  return ticks() / (kSysTickHz / 1'000'000u);
}

uint64_t instructions() {
  return ticks() * kInstructionsPerTick;
}

}  // namespace nmpcm::boards::qemu_m7

// Reading the time is what keeps the 64-bit extension current.
extern "C" void SysTick_Handler() {
  static_cast<void>(nmpcm::boards::qemu_m7::ticks());
}
