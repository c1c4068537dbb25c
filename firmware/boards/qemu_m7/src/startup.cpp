// Reset and exception entry for mps2-an500: vector table, FPU enable, .data
// copy, .bss clear, stack painting, static constructors, then main().
#include <cstddef>
#include <cstdint>

#include "nmpcm/boards/qemu_m7/bsp.hpp"
#include "startup_internal.hpp"

extern "C" {
// Linker script symbols.
extern uint32_t __data_start[], __data_end[], __data_load[];
extern uint32_t __bss_start[], __bss_end[];
extern uint32_t __stack_top[], __stack_limit[];
extern void (*__preinit_array_start[])();
extern void (*__preinit_array_end[])();
extern void (*__init_array_start[])();
extern void (*__init_array_end[])();

int main();
void Reset_Handler();
void nmpcm_reset_c();
void Default_Handler();
void HardFault_Handler();
void SysTick_Handler();
void Uart0Rx_Handler();

// Called on a pure virtual call; there is no one to throw to.
void __cxa_pure_virtual() {
  nmpcm::boards::qemu_m7::fatal("pure virtual call");
}
}

// The FPU must be on before the first floating-point instruction, and the
// hard-float ABI lets the compiler use s/d registers anywhere in C++ code, so
// the enable is written in assembly ahead of any compiled code.
__attribute__((naked)) void Reset_Handler() {
  __asm volatile(
      "ldr r0, =0xE000ED88      \n"  // CPACR
      "ldr r1, [r0]             \n"
      "orr r1, r1, #(0xF << 20) \n"  // CP10, CP11 full access
      "str r1, [r0]             \n"
      "dsb                      \n"
      "isb                      \n"
      "b nmpcm_reset_c          \n");
}

// The word startup paints the stack with, for the high-water mark.
constexpr uint32_t kStackPaint = 0xC5C5C5C5u;

void nmpcm_reset_c() {
  // Paint the stack below the current frame (leave 64 B for this function).
  uint32_t* sp;
  __asm volatile("mov %0, sp" : "=r"(sp));
  for (uint32_t* p = __stack_limit; p < sp - 16; ++p) {
    *p = kStackPaint;
  }
  for (uint32_t *src = __data_load, *dst = __data_start; dst < __data_end;) {
    *dst++ = *src++;
  }
  for (uint32_t* dst = __bss_start; dst < __bss_end;) {
    *dst++ = 0;
  }
  for (auto* f = __preinit_array_start; f < __preinit_array_end; ++f) (*f)();
  for (auto* f = __init_array_start; f < __init_array_end; ++f) (*f)();
  nmpcm::boards::qemu_m7::timing_init();
  const int rc = main();
  nmpcm::boards::qemu_m7::semihost_exit(rc);
}

namespace nmpcm::boards::qemu_m7 {

[[noreturn]] void fatal(const char* why) {
  semihost_write("[qemu_m7] fatal: ");
  semihost_write(why);
  semihost_write("\n");
  semihost_exit(kExitFatal);
}

size_t stack_size_bytes() {
  return static_cast<size_t>(reinterpret_cast<uintptr_t>(__stack_top) -
                             reinterpret_cast<uintptr_t>(__stack_limit));
}

size_t stack_free_bytes() {
  const uint32_t* p = __stack_limit;
  while (p < __stack_top && *p == kStackPaint) ++p;
  return static_cast<size_t>(reinterpret_cast<uintptr_t>(p) -
                             reinterpret_cast<uintptr_t>(__stack_limit));
}

size_t stack_high_water_bytes() {
  return stack_size_bytes() - stack_free_bytes();
}

size_t static_ram_bytes() {
  return static_cast<size_t>(reinterpret_cast<uintptr_t>(__bss_end) -
                             reinterpret_cast<uintptr_t>(__data_start));
}

extern "C" uint32_t __text_end[];
size_t flash_bytes() {
  return static_cast<size_t>(reinterpret_cast<uintptr_t>(__text_end)) +
         static_cast<size_t>(reinterpret_cast<uintptr_t>(__data_end) -
                             reinterpret_cast<uintptr_t>(__data_start));
}

}  // namespace nmpcm::boards::qemu_m7

void Default_Handler() {
  nmpcm::boards::qemu_m7::fatal("unexpected interrupt");
}

void HardFault_Handler() {
  volatile uint32_t* const cfsr = reinterpret_cast<volatile uint32_t*>(0xE000ED28u);
  nmpcm::boards::qemu_m7::TextBuf t;
  t.str("HardFault CFSR=").u64(*cfsr);
  nmpcm::boards::qemu_m7::fatal(t.c_str());
}

// Vector table: 16 system exceptions + 32 external interrupts (mps2-an500
// uses IRQ 0..21: UART0 RX = 0, UART0 TX = 1, ...).
using Vector = void (*)();
constexpr int kExternalIrqs = 32;
__attribute__((section(".isr_vector"), used)) const Vector g_vectors[16 + kExternalIrqs] = {
    reinterpret_cast<Vector>(__stack_top),
    Reset_Handler,
    Default_Handler,    // NMI
    HardFault_Handler,  // HardFault
    HardFault_Handler,  // MemManage
    HardFault_Handler,  // BusFault
    HardFault_Handler,  // UsageFault
    nullptr,
    nullptr,
    nullptr,
    nullptr,
    Default_Handler,  // SVCall
    Default_Handler,  // DebugMonitor
    nullptr,
    Default_Handler,  // PendSV
    SysTick_Handler,
    Uart0Rx_Handler,  // IRQ 0: UART0 RX
    Default_Handler,
    Default_Handler,
    Default_Handler,
    Default_Handler,
    Default_Handler,
    Default_Handler,
    Default_Handler,
    Default_Handler,
    Default_Handler,
    Default_Handler,
    Default_Handler,
    Default_Handler,
    Default_Handler,
    Default_Handler,
    Default_Handler,
    Default_Handler,
    Default_Handler,
    Default_Handler,
    Default_Handler,
    Default_Handler,
    Default_Handler,
    Default_Handler,
    Default_Handler,
    Default_Handler,
    Default_Handler,
    Default_Handler,
    Default_Handler,
    Default_Handler,
    Default_Handler,
    Default_Handler,
    Default_Handler,
};

// The Board interface has a virtual destructor, so the compiler emits deleting
// destructors that name operator delete; nothing here is ever heap-allocated,
// and defining these keeps newlib's free()/malloc() out of every image.
void operator delete(void*) noexcept {
  nmpcm::boards::qemu_m7::fatal("operator delete called (no heap)");
}
void operator delete(void*, size_t) noexcept {
  nmpcm::boards::qemu_m7::fatal("operator delete called (no heap)");
}
