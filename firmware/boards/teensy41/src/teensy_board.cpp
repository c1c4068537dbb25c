// TeensyBoard: LPUART6 (pins 0/1), GPT1 (1 MHz), DWT cycle counter, LED.
// Register addresses and fields: i.MX RT1060 reference manual (CCM, IOMUXC,
// LPUART, GPT, GPIO chapters) and the ARMv7-M architecture manual (DWT, SysTick).
#include "nmpcm/boards/teensy41/teensy_board.hpp"

#include <new>

extern "C" void nmpcm_t41_lpuart6_handler();
extern "C" void nmpcm_t41_systick_handler();
uint32_t nmpcm_t41_stack_free_bytes();

namespace nmpcm::boards::teensy41 {
namespace {

volatile uint32_t& reg(uintptr_t a) {
  return *reinterpret_cast<volatile uint32_t*>(a);
}

// CCM clock gates and the UART clock root.
constexpr uintptr_t kCcmCscdr1 = 0x400FC024u;  // bit 6 UART_CLK_SEL (1 = 24 MHz osc), 5:0 PODF
constexpr uintptr_t kCcmCcgr1 = 0x400FC06Cu;   // CG10 gpt1 bus, CG11 gpt1 serial
constexpr uintptr_t kCcmCcgr3 = 0x400FC074u;   // CG3 lpuart6
// IOMUXC pads of Teensy pins 0 (GPIO_AD_B0_03, LPUART6_RX = ALT2), 1 (GPIO_AD_B0_02,
// LPUART6_TX = ALT2), 13 (GPIO_B0_03, GPIO2_IO03 = ALT5).
constexpr uintptr_t kMuxAdB002 = 0x401F80C4u, kMuxAdB003 = 0x401F80C8u;
constexpr uintptr_t kPadAdB002 = 0x401F82B4u, kPadAdB003 = 0x401F82B8u;
constexpr uintptr_t kMuxB003 = 0x401F8148u;
constexpr uintptr_t kLpuart6RxSelectInput = 0x401F8550u;  // daisy: 1 = GPIO_AD_B0_03
// Pad control: DSE 6, speed 2, keeper enable (TX); plus pull-up 22 k (RX).
constexpr uint32_t kPadTx = (6u << 3) | (2u << 6) | (1u << 12);
constexpr uint32_t kPadRx = kPadTx | (1u << 13) | (3u << 14);
// LPUART6.
constexpr uintptr_t kLpuart6 = 0x40198000u;
constexpr uintptr_t kBaudReg = kLpuart6 + 0x10, kStat = kLpuart6 + 0x14, kCtrl = kLpuart6 + 0x18,
                    kData = kLpuart6 + 0x1C, kFifo = kLpuart6 + 0x28, kWater = kLpuart6 + 0x2C;
constexpr uint32_t kStatRdrf = 1u << 21, kStatTdre = 1u << 23;
constexpr uint32_t kStatErrors = (1u << 19) | (1u << 18) | (1u << 17) | (1u << 16);  // OR NF FE PF
constexpr uint32_t kCtrlRe = 1u << 18, kCtrlTe = 1u << 19, kCtrlRie = 1u << 21, kCtrlTie = 1u << 23;
// FIFO: TXFE enables the transmit FIFO (only while TE = 0); TXFIFOSIZE (6:4) its depth,
// 2^(n+1) words for n >= 1. WATER: TXWATER (1:0) = 0, so TDRE means an empty FIFO;
// TXCOUNT (10:8) the words in it.
constexpr uint32_t kFifoTxfe = 1u << 7;
constexpr uint32_t kUartClockHz = 24'000'000u;
constexpr uint32_t kLpuart6Irq = 25;
// GPT1: free-running up-counter from the 24 MHz oscillator, /12 then /2 = 1 MHz.
constexpr uintptr_t kGpt1 = 0x401EC000u;
constexpr uintptr_t kGptCr = kGpt1 + 0x00, kGptPr = kGpt1 + 0x04, kGptCnt = kGpt1 + 0x24;
constexpr uint32_t kGptCrEn = 1u << 0, kGptCrEnmod = 1u << 1, kGptCrFrr = 1u << 9,
                   kGptCrEn24m = 1u << 10, kGptCrSwr = 1u << 15, kGptClk24m = 5u << 6;
// GPIO2 (LED on bit 3).
constexpr uintptr_t kGpio2Gdir = 0x401BC004u, kGpio2Set = 0x401BC084u, kGpio2Clear = 0x401BC088u;
// DWT cycle counter and SysTick.
constexpr uintptr_t kDemcr = 0xE000EDFCu, kDwtCtrl = 0xE0001000u, kDwtCyccnt = 0xE0001004u,
                    kDwtLar = 0xE0001FB0u;
constexpr uintptr_t kSysTickCsr = 0xE000E010u, kSysTickRvr = 0xE000E014u, kSysTickCvr = 0xE000E018u;
constexpr uintptr_t kNvicIser0 = 0xE000E100u;

// Placement-new'd on first use: no static destructor (the firmware never exits).
alignas(TeensyBoard) unsigned char g_board_storage[sizeof(TeensyBoard)];
TeensyBoard* g_board = nullptr;

uint32_t irq_save() {
  uint32_t primask;
  __asm volatile("mrs %0, primask\n cpsid i" : "=r"(primask)::"memory");
  return primask;
}
void irq_restore(uint32_t primask) {
  __asm volatile("msr primask, %0" ::"r"(primask) : "memory");
}

}  // namespace

TeensyBoard& board() {
  if (g_board == nullptr) g_board = new (g_board_storage) TeensyBoard();
  return *g_board;
}

void TeensyBoard::init() {
  // Clocks: UART root from the 24 MHz oscillator, gates of LPUART6 and GPT1 on.
  reg(kCcmCscdr1) = (reg(kCcmCscdr1) & ~0x7Fu) | (1u << 6);
  reg(kCcmCcgr3) |= 3u << 6;
  reg(kCcmCcgr1) |= (3u << 20) | (3u << 22);
  // Pins.
  reg(kMuxAdB002) = 2;
  reg(kPadAdB002) = kPadTx;
  reg(kMuxAdB003) = 2;
  reg(kPadAdB003) = kPadRx;
  reg(kLpuart6RxSelectInput) = 1;
  reg(kMuxB003) = 5;
  reg(kGpio2Gdir) |= 1u << 3;
  set_led(false);
  // LPUART6 8N1: baud = clock / ((OSR + 1) * SBR) with 12x oversampling.
  reg(kCtrl) = 0;
  constexpr uint32_t kOsr = 11;
  constexpr uint32_t kSbr = kUartClockHz / ((kOsr + 1) * kBaud);
  static_assert(kSbr >= 1 && kUartClockHz % ((kOsr + 1) * kBaud) == 0, "exact baud rate");
  reg(kBaudReg) = (kOsr << 24) | kSbr;
  reg(kStat) = kStatErrors;  // clear sticky errors (write 1)
  head_ = tail_ = 0;
  tx_head_ = tx_tail_ = 0;
  reg(kFifo) |= kFifoTxfe;
  reg(kWater) = 0;
  const uint32_t fifo_size_code = (reg(kFifo) >> 4) & 7u;
  tx_fifo_words_ = fifo_size_code == 0 ? 1u : (1u << (fifo_size_code + 1u));
  reg(kCtrl) = kCtrlRe | kCtrlTe | kCtrlRie;
  reg(kNvicIser0) = 1u << kLpuart6Irq;
  // GPT1 at 1 MHz.
  reg(kGptCr) = 0;
  reg(kGptCr) = kGptCrSwr;
  while (reg(kGptCr) & kGptCrSwr) {
  }
  reg(kGptPr) = (11u << 12) | 1u;  // PRESCALER24M /12, PRESCALER /2
  reg(kGptCr) = kGptClk24m | kGptCrEn24m | kGptCrFrr | kGptCrEnmod;
  reg(kGptCr) |= kGptCrEn;
  // DWT cycle counter.
  reg(kDemcr) |= 1u << 24;  // TRCENA
  reg(kDwtLar) = 0xC5ACCE55u;
  reg(kDwtCyccnt) = 0;
  reg(kDwtCtrl) |= 1u;  // CYCCNTENA
  // Core clock against GPT1 over 10 ms, rounded to 1 MHz.
  const uint32_t g0 = reg(kGptCnt);
  const uint32_t c0 = reg(kDwtCyccnt);
  while (reg(kGptCnt) - g0 < 10'000u) {
  }
  const uint32_t c1 = reg(kDwtCyccnt);
  const uint32_t hz = (c1 - c0) * 100u;  // cycles in 10 ms -> Hz
  cpu_hz_ = (hz + 500'000u) / 1'000'000u * 1'000'000u;
  // SysTick at 1 kHz on the core clock: wakes the main loop, keeps now_us() extended.
  reg(kSysTickCsr) = 0;
  reg(kSysTickRvr) = cpu_hz_ / 1000u - 1u;
  reg(kSysTickCvr) = 0;
  reg(kSysTickCsr) = 7u;  // enable, interrupt, processor clock
}

size_t TeensyBoard::read(uint8_t* out, size_t capacity) {
  size_t n = 0;
  size_t tail = tail_;
  const size_t head = head_;
  while (n < capacity && tail != head) {
    out[n++] = ring_[tail];
    tail = (tail + 1) % kRxRingBytes;
  }
  tail_ = tail;
  return n;
}

size_t TeensyBoard::write(const uint8_t* data, size_t n) {
  // One slot stays empty (head == tail means empty). All or nothing: a frame cut short
  // would only cost the host a CRC error.
  size_t head = tx_head_;
  const size_t used = (head + kTxRingBytes - tx_tail_) % kTxRingBytes;
  if (n > kTxRingBytes - 1 - used) return 0;
  for (size_t i = 0; i < n; ++i) {
    tx_ring_[head] = data[i];
    head = head + 1 == kTxRingBytes ? 0 : head + 1;
  }
  __asm volatile("dmb" ::: "memory");  // the bytes before the index the ISR reads
  tx_head_ = head;
  // The ISR clears TIE when the ring runs empty: set it under PRIMASK (CTRL is shared).
  const uint32_t primask = irq_save();
  reg(kCtrl) |= kCtrlTie;
  irq_restore(primask);
  return n;
}

uint64_t TeensyBoard::now_us() {
  const uint32_t primask = irq_save();
  const uint32_t t = reg(kGptCnt);
  if (t < last_gpt_) ++gpt_wraps_;
  last_gpt_ = t;
  const uint64_t us = (static_cast<uint64_t>(gpt_wraps_) << 32) | t;
  irq_restore(primask);
  return us;
}

uint32_t TeensyBoard::cycles() {
  return reg(kDwtCyccnt);
}

void TeensyBoard::set_motors(const float rotor_radps[4]) {
  for (int i = 0; i < 4; ++i) motors_[i] = rotor_radps[i];
}

void TeensyBoard::set_led(bool on) {
  reg(on ? kGpio2Set : kGpio2Clear) = 1u << 3;
}

uint32_t TeensyBoard::stack_free_bytes() {
  return nmpcm_t41_stack_free_bytes();
}

app::BoardInfo TeensyBoard::info() const {
  app::BoardInfo b;
  b.board = protocol::Board::kTeensy41;
  b.cpu_hz = cpu_hz_;
  b.boot_counter = 1;  // no persistent counter in this glue
  b.capabilities = 0;
  b.service_bound_us = kServiceBoundUs;
  return b;
}

void TeensyBoard::wait_for_work() {
  __asm volatile("cpsid i" ::: "memory");
  if (head_ == tail_) __asm volatile("dsb\n wfi" ::: "memory");
  __asm volatile("cpsie i\n isb" ::: "memory");
}

void TeensyBoard::on_irq() {
  reg(kStat) = kStatErrors;
  // Transmit: top the FIFO up from the ring; no more transmit interrupts once it is empty.
  if ((reg(kCtrl) & kCtrlTie) != 0) {
    size_t tail = tx_tail_;
    const size_t head = tx_head_;
    while (tail != head && ((reg(kWater) >> 8) & 7u) < tx_fifo_words_) {
      reg(kData) = tx_ring_[tail];
      tail = tail + 1 == kTxRingBytes ? 0 : tail + 1;
    }
    tx_tail_ = tail;
    if (tail == head) reg(kCtrl) &= ~kCtrlTie;
  }
  while (reg(kStat) & kStatRdrf) {
    const uint8_t byte = static_cast<uint8_t>(reg(kData));
    const size_t head = head_;
    const size_t next = (head + 1) % kRxRingBytes;
    if (next == tail_) {
      ++rx_overflow_bytes_;
      continue;
    }
    ring_[head] = byte;
    head_ = next;
  }
}

}  // namespace nmpcm::boards::teensy41

extern "C" void nmpcm_t41_lpuart6_handler() {
  nmpcm::boards::teensy41::board().on_irq();
}

extern "C" void nmpcm_t41_systick_handler() {
  static_cast<void>(nmpcm::boards::teensy41::board().now_us());
}
