// QemuBoard: the App's Board over the BSP (UART0, timer, instruction counter).
#include "nmpcm/boards/qemu_m7/qemu_board.hpp"

#include "nmpcm/boards/qemu_m7/bsp.hpp"

namespace nmpcm::boards::qemu_m7 {

void QemuBoard::init() {
  uart0().init();
}

size_t QemuBoard::read(uint8_t* out, size_t capacity) {
  return uart0().read(out, capacity);
}

size_t QemuBoard::write(const uint8_t* data, size_t n) {
  // Polled transmit: QEMU drains the holding register into the chardev, so a
  // frame (<= protocol::kMaxFrameBytes) is out before write() returns.
  uart0().write(data, n);
  return n;
}

uint64_t QemuBoard::now_us() {
  return qemu_m7::now_us();
}

uint32_t QemuBoard::cycles() {
  // Wraps after 4.29 s of virtual time; the App only uses differences.
  return static_cast<uint32_t>(instructions());
}

void QemuBoard::set_motors(const float rotor_radps[4]) {
  for (int i = 0; i < 4; ++i) motors_[i] = rotor_radps[i];
}

uint32_t QemuBoard::stack_free_bytes() {
  return static_cast<uint32_t>(qemu_m7::stack_free_bytes());
}

app::BoardInfo QemuBoard::info() const {
  app::BoardInfo b;
  b.board = protocol::Board::kQemuM7;
  b.cpu_hz = kCyclesHz;
  b.boot_counter = 1;  // no persistent storage: every start is the first boot
  b.capabilities = protocol::kCapInstructionCount;
  b.service_bound_us = kServiceBoundUs;
  return b;
}

void QemuBoard::wait_for_work() {
  // With PRIMASK set a pending interrupt still ends WFI, so a byte that
  // arrives between the check and the WFI cannot be slept through.
  __asm volatile("cpsid i" ::: "memory");
  if (uart0().available() == 0) {
    __asm volatile("dsb\n wfi" ::: "memory");
  }
  __asm volatile("cpsie i\n isb" ::: "memory");
}

}  // namespace nmpcm::boards::qemu_m7
