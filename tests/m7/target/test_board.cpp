// Checks of the board support itself: the instruction counter against a loop
// of known length, the time base, the stack high-water mark, text output.
#include <cstdint>
#include <cstring>

#include "nmpcm/boards/qemu_m7/bsp.hpp"
#include "target_test.hpp"

extern "C" void nmpcm_calibration_loop(uint32_t n);

namespace bsp = nmpcm::boards::qemu_m7;

namespace {

uint64_t measure_loop(uint32_t n) {
  const uint64_t t0 = bsp::instructions();
  nmpcm_calibration_loop(n);
  return bsp::instructions() - t0;
}

// Uses about `bytes` of stack and returns a value that depends on all of it.
__attribute__((noinline)) uint32_t use_stack(size_t bytes) {
  volatile uint8_t block[8192];
  const size_t n = bytes < sizeof block ? bytes : sizeof block;
  for (size_t i = 0; i < n; ++i) block[i] = static_cast<uint8_t>(i);
  uint32_t sum = 0;
  for (size_t i = 0; i < n; ++i) sum += block[i];
  return sum;
}

}  // namespace

// The loop runs 2 n + 1 instructions (objdump-checked on the host); the
// difference of two lengths cancels the fixed cost of reading the counter.
// Tolerance: 2 counter quanta (40 instructions each) plus the SysTick ISRs
// that fall into the window (1 per ms = per 1e6 instructions, < 40 each).
NMPCM_TEST(Board, InstructionCounterMatchesKnownLoop) {
  const uint32_t n_short = 100'000, n_long = 1'100'000;
  const double measured =
      static_cast<double>(measure_loop(n_long)) - static_cast<double>(measure_loop(n_short));
  const double expected = 2.0 * static_cast<double>(n_long - n_short);
  NMPCM_EXPECT_NEAR(measured, expected, 2.0 * bsp::kInstructionsPerTick + 3.0 * 40.0);
}

// A single measurement's fixed overhead is small: a few tens of instructions.
NMPCM_TEST(Board, InstructionCounterOverheadIsSmall) {
  const double measured = static_cast<double>(measure_loop(50'000));
  NMPCM_EXPECT_NEAR(measured, 100'001.0, 200.0);
}

NMPCM_TEST(Board, TicksAreMonotonicAcrossSysTickPeriods) {
  uint64_t prev = bsp::ticks();
  bool ok = true;
  // 3 ms of virtual time: crosses several SysTick reloads.
  for (int i = 0; i < 30'000 && ok; ++i) {
    nmpcm_calibration_loop(50);
    const uint64_t t = bsp::ticks();
    ok = t >= prev;
    prev = t;
  }
  NMPCM_EXPECT_TRUE(ok);
}

NMPCM_TEST(Board, MicrosecondsFollowInstructions) {
  const uint64_t us0 = bsp::now_us();
  nmpcm_calibration_loop(1'000'000);  // 2 ms at 1 ns per instruction
  const uint64_t us = bsp::now_us() - us0;
  NMPCM_EXPECT_NEAR(static_cast<double>(us), 2000.0, 2.0);
}

NMPCM_TEST(Board, StackHighWaterSeesDeepCall) {
  const size_t before = bsp::stack_high_water_bytes();
  NMPCM_EXPECT_TRUE(before < bsp::stack_size_bytes());
  NMPCM_EXPECT_TRUE(use_stack(6000) > 0u);
  const size_t after = bsp::stack_high_water_bytes();
  NMPCM_EXPECT_TRUE(after >= 6000u);
  NMPCM_EXPECT_TRUE(after >= before);
  NMPCM_EXPECT_EQ(bsp::stack_free_bytes() + after, bsp::stack_size_bytes());
}

NMPCM_TEST(Board, FootprintSymbolsAreSane) {
  NMPCM_EXPECT_TRUE(bsp::flash_bytes() > 1000u);
  NMPCM_EXPECT_TRUE(bsp::static_ram_bytes() < 512u * 1024u);
}

NMPCM_TEST(Board, TextBufFormatsNumbers) {
  bsp::TextBuf t;
  t.u64(0).str(" ").i64(-42).str(" ").u64(18446744073709551615ull).str(" ").f(-3.14159, 3);
  NMPCM_EXPECT_TRUE(std::strcmp(t.c_str(), "0 -42 18446744073709551615 -3.142") == 0);
  t.clear();
  t.i64(-9223372036854775807ll - 1).str(" ").f(2.0, 0).str(" ").f(0.05, 1);
  NMPCM_EXPECT_TRUE(std::strcmp(t.c_str(), "-9223372036854775808 2 0.1") == 0);
}

NMPCM_TEST(Board, FpuComputesInBothPrecisions) {
  volatile float a = 1.5f;
  volatile double b = 2.25;
  NMPCM_EXPECT_NEAR(a * a, 2.25f, 0.0f);
  NMPCM_EXPECT_NEAR(__builtin_sqrt(b), 1.5, 0.0);
}
