// CMSDK APB UART (ARM DDI 0479): DATA, STATE, CTRL, INTSTATUS/INTCLEAR, BAUDDIV.
#include <cstddef>
#include <cstdint>

#include "nmpcm/boards/qemu_m7/bsp.hpp"

namespace nmpcm::boards::qemu_m7 {
namespace {

struct UartRegs {
  volatile uint32_t data;
  volatile uint32_t state;      // bit 0 TX full, bit 1 RX full
  volatile uint32_t ctrl;       // bit 0 TX en, 1 RX en, 2 TX irq en, 3 RX irq en
  volatile uint32_t intstatus;  // write 1 to clear
  volatile uint32_t bauddiv;
};
constexpr uint32_t kStateTxFull = 1u << 0, kStateRxFull = 1u << 1;
constexpr uint32_t kCtrlTxEn = 1u << 0, kCtrlRxEn = 1u << 1, kCtrlRxIrqEn = 1u << 3;
constexpr uint32_t kIntRx = 1u << 1;

UartRegs* regs(uintptr_t base) {
  return reinterpret_cast<UartRegs*>(base);
}
volatile uint32_t* nvic_iser() {
  return reinterpret_cast<volatile uint32_t*>(0xE000E100u);
}

Uart g_uart0(0x40004000u, 0);

}  // namespace

Uart& uart0() {
  return g_uart0;
}

void Uart::init() {
  UartRegs* r = regs(base_);
  r->ctrl = 0;
  r->bauddiv = 16;  // the minimum the CMSDK UART accepts; QEMU ignores the rate
  head_ = 0;
  tail_ = 0;
  stats_ = {};
  r->intstatus = kIntRx;
  r->ctrl = kCtrlTxEn | kCtrlRxEn | kCtrlRxIrqEn;
  const uint32_t irq = static_cast<uint32_t>(rx_irq_);
  nvic_iser()[irq / 32u] = 1u << (irq % 32u);
}

void Uart::write(const uint8_t* data, size_t n) {
  UartRegs* r = regs(base_);
  for (size_t i = 0; i < n; ++i) {
    while (r->state & kStateTxFull) {
    }
    r->data = data[i];
  }
  stats_.tx_bytes += static_cast<uint32_t>(n);
}

size_t Uart::available() const {
  const size_t head = head_;
  const size_t tail = tail_;
  return (head + kRxRingBytes - tail) % kRxRingBytes;
}

size_t Uart::read(uint8_t* out, size_t cap) {
  size_t n = 0;
  size_t tail = tail_;
  const size_t head = head_;
  while (n < cap && tail != head) {
    out[n++] = ring_[tail];
    tail = (tail + 1) % kRxRingBytes;
  }
  tail_ = tail;
  return n;
}

void Uart::on_rx_irq() {
  UartRegs* r = regs(base_);
  r->intstatus = kIntRx;
  while (r->state & kStateRxFull) {
    const uint8_t byte = static_cast<uint8_t>(r->data);
    const size_t head = head_;
    const size_t next = (head + 1) % kRxRingBytes;
    if (next == tail_) {
      ++stats_.rx_overflow_bytes;
      continue;
    }
    ring_[head] = byte;
    head_ = next;
    ++stats_.rx_bytes;
  }
}

}  // namespace nmpcm::boards::qemu_m7

extern "C" void Uart0Rx_Handler() {
  nmpcm::boards::qemu_m7::uart0().on_rx_irq();
}
