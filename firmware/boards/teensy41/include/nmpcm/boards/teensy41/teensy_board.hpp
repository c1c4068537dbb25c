// Bare-metal board glue for the Teensy 4.1 (i.MX RT1062, Cortex-M7), no
// Teensyduino: the App's Board over
//  - LPUART6 on Teensy pins 0 (RX) and 1 (TX) ("Serial1"), 8N1 at kBaud from
//    the 24 MHz oscillator, interrupt-driven receive into a ring and transmit
//    from a ring into the LPUART's FIFO: write() never waits (a frame that does
//    not fit in the transmit ring is refused whole; the App counts it).
//    NOT the USB port: a USB CDC device stack is not part of this glue (see
//    docs/boards.md); connect a 3.3 V USB-serial adapter to pins 0/1/GND.
//  - GPT1 free-running at 1 MHz from the 24 MHz oscillator: now_us();
//  - the DWT cycle counter (ARM_DWT_CYCCNT): cycles(), at the core clock
//    measured against GPT1 at boot (the clock the boot ROM left: this glue does
//    not reprogram the ARM PLL to 600 MHz);
//  - the orange LED on pin 13 (GPIO2 bit 3): on while armed.
// Motor outputs: the last command is kept; no ESC PWM is generated yet.
// Nothing here has run on a board (none is available where it was written).
#pragma once

#include <cstddef>
#include <cstdint>

#include "nmpcm/app/board.hpp"

namespace nmpcm::boards::teensy41 {

inline constexpr uint32_t kBaud = 1'000'000;  // LPUART6 [bit/s]

class TeensyBoard final : public app::Board {
 public:
  static constexpr size_t kRxRingBytes = 2048;
  // [bytes] 20 ms of the link at kBaud (100 kB/s), 15 of the largest frames (134 B).
  static constexpr size_t kTxRingBytes = 2048;
  // BoardInfo::service_bound_us: the same loop as qemu_m7 (App::poll() after every
  // interrupt, SysTick at 1 kHz among them): 1000 us + 500 us of one pass's work.
  static constexpr uint32_t kServiceBoundUs = 1500;

  // Clocks, pins, LPUART6, GPT1, DWT, SysTick; measures the core clock.
  void init();
  size_t read(uint8_t* out, size_t capacity) override;
  size_t write(const uint8_t* data, size_t n) override;
  uint64_t now_us() override;
  uint32_t cycles() override;
  void set_motors(const float rotor_radps[4]) override;
  void set_led(bool on) override;
  uint32_t stack_free_bytes() override;
  app::BoardInfo info() const override;

  // Sleeps until an interrupt unless a received byte is waiting.
  void wait_for_work();
  // LPUART6 interrupt body: received bytes into the receive ring, the transmit ring
  // into the transmit FIFO (the transmit interrupt is on while the ring holds bytes).
  void on_irq();
  // Core clock measured at init() [Hz].
  uint32_t cpu_hz() const { return cpu_hz_; }

 private:
  uint8_t ring_[kRxRingBytes] = {};
  volatile size_t head_ = 0;  // written by the ISR
  volatile size_t tail_ = 0;  // written by read()
  uint32_t rx_overflow_bytes_ = 0;
  uint8_t tx_ring_[kTxRingBytes] = {};
  volatile size_t tx_head_ = 0;  // next free slot, written by write()
  volatile size_t tx_tail_ = 0;  // oldest unsent byte, written by the ISR
  uint32_t tx_fifo_words_ = 1;   // depth of the LPUART's transmit FIFO (read at init())
  uint32_t cpu_hz_ = 0;
  uint32_t last_gpt_ = 0;
  uint32_t gpt_wraps_ = 0;
  float motors_[4] = {};
};

// The one board instance (the LPUART6 ISR needs it).
TeensyBoard& board();

}  // namespace nmpcm::boards::teensy41
