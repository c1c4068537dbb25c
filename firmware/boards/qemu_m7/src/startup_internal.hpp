// Internals shared by the board's sources (not part of the public API).
#pragma once

namespace nmpcm::boards::qemu_m7 {

// Exit status of an image stopped by a fault (HardFault, unexpected IRQ).
inline constexpr int kExitFatal = 70;

// Reports `why` by semihosting and ends the emulation with kExitFatal.
[[noreturn]] void fatal(const char* why);

}  // namespace nmpcm::boards::qemu_m7
