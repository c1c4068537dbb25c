// Board support for QEMU's mps2-an500 (Cortex-M7, FPv5-D16): memory map,
// CMSDK UART, time base (CMSDK timer 0 + SysTick), semihosting, stack painting.
//
// Memory map (QEMU 7.2 `info mtree`): code in ZBT SSRAM1 at 0x00000000 (4 MB),
// data in SSRAM2/3 at 0x20000000 (4 MB; the linker script uses 512 kB, the
// Teensy 4.1's RAM1, so a build that would not fit there fails here too),
// timer 0 (CMSDK APB timer) at 0x40000000, UART0..2 (CMSDK APB UART) at
// 0x40004000/5000/6000, SysTick at 0xE000E010.
//
// Time: QEMU clocks SysTick and the CMSDK timers from the 25 MHz system clock
// (timer 0 is the free-running time base, SysTick the 1 kHz tick). With -icount shift=0
// the virtual clock advances exactly 1 ns per executed instruction, so one
// tick of the 25 MHz timer is 40 instructions; instructions() is therefore an instruction
// counter with a resolution of 40 instructions (QEMU does not emulate the DWT
// cycle counter). tests/m7 proves the factor on a loop of known length.
#pragma once

#include <cstddef>
#include <cstdint>

namespace nmpcm::boards::qemu_m7 {

// ---- Time base ------------------------------------------------------------

// SysTick input clock on mps2-an500 [Hz] (QEMU's SYSCLK_FRQ).
inline constexpr uint32_t kSysTickHz = 25'000'000;
// SysTick interrupt rate [Hz]; the ISR extends the 24-bit counter to 64 bits
// and wakes the main loop out of WFI.
inline constexpr uint32_t kTickIrqHz = 1000;
// Virtual-clock rate under -icount shift=0: instructions per second.
inline constexpr uint32_t kInstructionsPerSecond = 1'000'000'000;
// Instructions per SysTick tick under -icount shift=0.
inline constexpr uint32_t kInstructionsPerTick = kInstructionsPerSecond / kSysTickHz;

// Starts SysTick (processor clock, kTickIrqHz interrupt). Called by startup.
void timing_init();
// SysTick ticks (kSysTickHz) since timing_init; monotonic, safe in any context.
uint64_t ticks();
// Microseconds since timing_init.
uint64_t now_us();
// Executed instructions since timing_init under -icount shift=0 (ticks * 40).
uint64_t instructions();

// ---- CMSDK APB UART ---------------------------------------------------------

// Counters of one UART.
struct UartStats {
  uint32_t rx_bytes;           // bytes moved from the data register to the ring
  uint32_t rx_overflow_bytes;  // bytes lost because the ring was full
  uint32_t tx_bytes;           // bytes written to the data register
};

// Interrupt-driven receive into a fixed ring buffer, polled transmit.
// QEMU's UART holds one received byte and back-pressures the character device
// while it is full, so no byte is lost as long as the ring has room.
class Uart {
 public:
  static constexpr size_t kRxRingBytes = 1024;  // > 7 largest frames (134 B encoded)

  // base: register block address; rx_irq: NVIC number of its RX interrupt.
  constexpr Uart(uintptr_t base, int rx_irq) : base_(base), rx_irq_(rx_irq) {}
  // Enables TX and RX and the RX interrupt in the UART and the NVIC.
  void init();
  // Writes all n bytes, waiting while the TX holding register is full.
  void write(const uint8_t* data, size_t n);
  // Moves up to cap received bytes out of the ring; returns how many.
  size_t read(uint8_t* out, size_t cap);
  // Bytes waiting in the ring.
  size_t available() const;
  // RX interrupt body: drains the data register into the ring.
  void on_rx_irq();
  // Counters since init().
  const UartStats& stats() const { return stats_; }

 private:
  uintptr_t base_;
  int rx_irq_;
  uint8_t ring_[kRxRingBytes] = {};
  volatile size_t head_ = 0;  // written by the ISR
  volatile size_t tail_ = 0;  // written by read()
  UartStats stats_ = {};
};

// UART0 at 0x40004000 (RX IRQ 0): QEMU's first -serial device.
Uart& uart0();

// ---- Semihosting (QEMU: -semihosting-config enable=on,target=native) -------

// Writes a NUL-terminated string to the host's stdout (SYS_WRITE0).
void semihost_write(const char* text);
// Ends the emulation with the given exit status (SYS_EXIT_EXTENDED with
// ADP_Stopped_ApplicationExit; QEMU 7.2 exits with `status`).
[[noreturn]] void semihost_exit(int status);
// Copies the command line given by QEMU's -append into out (NUL-terminated,
// SYS_GET_CMDLINE); returns false if there is none or it does not fit.
bool semihost_cmdline(char* out, size_t cap);

// ---- Stack ------------------------------------------------------------------

// Size of the main stack reserved by the linker script [B].
size_t stack_size_bytes();
// Deepest stack use so far [B]: startup paints the stack with a pattern and
// this finds the lowest overwritten word.
size_t stack_high_water_bytes();
// Stack never touched so far [B] (= size - high-water mark).
size_t stack_free_bytes();

// ---- Image footprint from linker symbols -----------------------------------

// .data + .bss [B] (static RAM, without the stack).
size_t static_ram_bytes();
// .text + .rodata + .data initialisers [B] (what a flash would hold).
size_t flash_bytes();

// ---- Small text output helpers (no printf: keeps newlib's stdio out) -------

// Fixed-capacity string builder for semihosting and log lines.
class TextBuf {
 public:
  static constexpr size_t kCapacity = 256;
  // Appends a string (truncates at capacity).
  TextBuf& str(const char* s);
  // Appends an unsigned / signed decimal integer.
  TextBuf& u64(uint64_t v);
  TextBuf& i64(int64_t v);
  // Appends a float with `decimals` digits after the point (|v| < 1e15).
  TextBuf& f(double v, int decimals);
  // The NUL-terminated text so far.
  const char* c_str() const { return buf_; }
  void clear() {
    len_ = 0;
    buf_[0] = '\0';
  }

 private:
  char buf_[kCapacity] = {};
  size_t len_ = 0;
};

}  // namespace nmpcm::boards::qemu_m7
