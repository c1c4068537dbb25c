// The App's Board on QEMU mps2-an500: the protocol on UART0 (QEMU's first
// -serial device), time from the CMSDK timer, and an instruction counter in
// place of a cycle counter (QEMU has no DWT CYCCNT; under -icount shift=0 one
// executed instruction is one ns of virtual time, so cycles() counts
// instructions at cpu_hz = 1e9 and HelloAck carries kCapInstructionCount).
// There are no motors: set_motors() keeps the last command for inspection.
#pragma once

#include <cstddef>
#include <cstdint>

#include "nmpcm/app/board.hpp"

namespace nmpcm::boards::qemu_m7 {

class QemuBoard final : public app::Board {
 public:
  // Instructions per second of virtual time under -icount shift=0.
  static constexpr uint32_t kCyclesHz = 1'000'000'000u;
  // BoardInfo::service_bound_us: the main loop (firmware/main.cpp) runs App::poll() after
  // every interrupt and the 1 kHz SysTick is one, so two passes are at most one SysTick
  // period (1000 us) plus one pass's work apart; 500 us covers that work without a solve
  // (a valid SensorFrame restarts the timeout): a Status, the probe frames one 64 x 64 B
  // read can hold, or a Config's controller reconfiguration (docs/reliability.md).
  static constexpr uint32_t kServiceBoundUs = 1500;

  // Starts UART0 (interrupt-driven receive).
  void init();
  size_t read(uint8_t* out, size_t capacity) override;
  size_t write(const uint8_t* data, size_t n) override;
  uint64_t now_us() override;
  uint32_t cycles() override;
  void set_motors(const float rotor_radps[4]) override;
  uint32_t stack_free_bytes() override;
  app::BoardInfo info() const override;

  // The last rotor command [rad/s].
  const float* motors() const { return motors_; }
  // Sleeps until an interrupt (UART byte or the 1 kHz SysTick) unless a received
  // byte is already waiting; the check and the sleep are atomic.
  void wait_for_work();

 private:
  float motors_[4] = {};
};

}  // namespace nmpcm::boards::qemu_m7
