// Reset entry of the bare-metal Teensy 4.1 image (called by the boot ROM
// through the IVT, running in place from flash):
//  1. FlexRAM: all 16 banks to DTCM (512 kB at 0x20000000), before any stack use;
//  2. stack pointer to the top of DTCM, FPU on (CPACR);
//  3. vector table (VTOR), .data copy, .bss clear, stack paint, I-cache on,
//     static constructors, main().
#include <cstddef>
#include <cstdint>

extern "C" {
extern uint32_t __data_start[], __data_end[], __data_load[];
extern uint32_t __bss_start[], __bss_end[];
extern uint32_t __stack_top[], __stack_limit[];
extern void (*__preinit_array_start[])();
extern void (*__preinit_array_end[])();
extern void (*__init_array_start[])();
extern void (*__init_array_end[])();
int main();
void nmpcm_t41_reset();
void nmpcm_t41_reset_c();
void nmpcm_t41_default_handler();
void nmpcm_t41_lpuart6_handler();
void nmpcm_t41_systick_handler();
void __cxa_pure_virtual() {
  nmpcm_t41_default_handler();
}
}

// IOMUXC_GPR (0x400AC000): GPR17 bank kinds (2 bits per 32 kB bank: 10 = DTCM),
// GPR16 bit 2 selects GPR17 over the fuses (bit 1 DTCM enable, bit 0 ITCM
// enable: off, no bank is ITCM), GPR14 the TCM size fields (0xA = 512 kB).
__attribute__((naked)) void nmpcm_t41_reset() {
  __asm volatile(
      "ldr r0, =0x400AC000      \n"
      "ldr r1, =0xAAAAAAAA      \n"
      "str r1, [r0, #0x44]      \n"  // GPR17: 16 x DTCM
      "ldr r1, =0x00000006      \n"
      "str r1, [r0, #0x40]      \n"  // GPR16: bank config from GPR17, DTCM on
      "ldr r1, =0x00AA0000      \n"
      "str r1, [r0, #0x38]      \n"  // GPR14: DTCM and ITCM size fields
      "dsb                      \n"
      "isb                      \n"
      "ldr r0, =__stack_top     \n"
      "mov sp, r0               \n"
      "ldr r0, =0xE000ED88      \n"  // CPACR: CP10, CP11 full access
      "ldr r1, [r0]             \n"
      "orr r1, r1, #(0xF << 20) \n"
      "str r1, [r0]             \n"
      "dsb                      \n"
      "isb                      \n"
      "b nmpcm_t41_reset_c      \n");
}

namespace {
constexpr uint32_t kStackPaint = 0xC5C5C5C5u;
volatile uint32_t* reg(uintptr_t a) {
  return reinterpret_cast<volatile uint32_t*>(a);
}
}  // namespace

const void* nmpcm_t41_vector_table();

void nmpcm_t41_reset_c() {
  *reg(0xE000ED08u) =
      static_cast<uint32_t>(reinterpret_cast<uintptr_t>(nmpcm_t41_vector_table()));  // VTOR
  uint32_t* sp;
  __asm volatile("mov %0, sp" : "=r"(sp));
  for (uint32_t* p = __stack_limit; p < sp - 16; ++p) *p = kStackPaint;
  for (uint32_t *src = __data_load, *dst = __data_start; dst < __data_end;) *dst++ = *src++;
  for (uint32_t* dst = __bss_start; dst < __bss_end;) *dst++ = 0;
  // Instruction cache on (code runs from flash): invalidate all, then CCR.IC.
  __asm volatile("dsb\n isb" ::: "memory");
  *reg(0xE000EF50u) = 0;  // ICIALLU
  __asm volatile("dsb\n isb" ::: "memory");
  *reg(0xE000ED14u) |= 1u << 17;  // CCR.IC
  __asm volatile("dsb\n isb" ::: "memory");
  for (auto* f = __preinit_array_start; f < __preinit_array_end; ++f) (*f)();
  for (auto* f = __init_array_start; f < __init_array_end; ++f) (*f)();
  main();
  for (;;) {
  }
}

// Stack never written since reset [B].
uint32_t nmpcm_t41_stack_free_bytes() {
  const uint32_t* p = __stack_limit;
  while (p < __stack_top && *p == kStackPaint) ++p;
  return static_cast<uint32_t>(reinterpret_cast<uintptr_t>(p) -
                               reinterpret_cast<uintptr_t>(__stack_limit));
}

// A fault or an unexpected interrupt: motors are never driven by this glue,
// so stop here with the LED blinking fast (visible without a debugger).
void nmpcm_t41_default_handler() {
  __asm volatile("cpsid i" ::: "memory");
  for (;;) {
    *reg(0x401BC084u) = 1u << 3;  // GPIO2 DR_SET: LED on
    for (volatile uint32_t i = 0; i < 2'000'000u; ++i) {
    }
    *reg(0x401BC088u) = 1u << 3;  // GPIO2 DR_CLEAR
    for (volatile uint32_t i = 0; i < 2'000'000u; ++i) {
    }
  }
}

void operator delete(void*) noexcept {
  nmpcm_t41_default_handler();
}
void operator delete(void*, size_t) noexcept {
  nmpcm_t41_default_handler();
}

// Vector table: initial SP, 15 system exceptions, 160 i.MX RT1062 interrupts.
// Built by a constexpr function (function and object addresses are constant
// expressions), so it is linked into flash as is.
namespace {
using Handler = void (*)();
constexpr int kIrqs = 160;
constexpr int kLpuart6Irq = 25;
constexpr int kSysTickException = 15;
struct VectorTable {
  uint32_t* initial_sp;
  Handler entry[15 + kIrqs];  // exception 1 (reset) .. 15, then IRQ 0..159
};
constexpr VectorTable make_vectors() {
  VectorTable t{};
  t.initial_sp = __stack_top;
  for (Handler& h : t.entry) h = &nmpcm_t41_default_handler;
  t.entry[0] = &nmpcm_t41_reset;
  t.entry[kSysTickException - 1] = &nmpcm_t41_systick_handler;
  t.entry[15 + kLpuart6Irq] = &nmpcm_t41_lpuart6_handler;
  return t;
}
__attribute__((section(".isr_vector"), used)) constexpr VectorTable kVectors = make_vectors();
}  // namespace

const void* nmpcm_t41_vector_table() {
  return &kVectors;
}
