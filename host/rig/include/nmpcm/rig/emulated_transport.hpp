// How the rig opens its link. "emulated" is the in-process EmulatedMcu (the
// firmware's host board linked into the rig) behind a Transport, so every byte
// still goes through the real protocol codec; every other spec (pty, qemu,
// serial:PATH) goes to host/link's open_transport.
#pragma once

#include <memory>
#include <string>

#include "nmpcm/link/transport.hpp"

namespace nmpcm::rig {

// Opens the link named by mcu_spec. virtual_cycles: the emulated MCU reports
// solve times from its virtual clock (bit-exact repeatable logs) instead of the
// host's steady clock. Throws link::LinkError.
std::unique_ptr<link::Transport> open_rig_transport(const std::string& mcu_spec,
                                                    const link::LinkOptions& options,
                                                    bool virtual_cycles = false);

// The in-process MCU as a Transport (virtual clock driven by set_mcu_time_us).
// Throws link::LinkError(kNotImplemented) if this build has no host board.
std::unique_ptr<link::Transport> make_in_process_mcu(uint32_t boot_counter,
                                                     bool virtual_cycles = false);

}  // namespace nmpcm::rig
