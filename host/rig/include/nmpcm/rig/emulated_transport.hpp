// How the rig opens its link: host/link's open_transport for every spec; for
// "emulated", the in-process EmulatedMcu (firmware host board) behind a
// Transport, if host/link's build has no emulated transport of its own.
#pragma once

#include <memory>
#include <string>

#include "nmpcm/link/transport.hpp"

namespace nmpcm::rig {

// Opens the link named by mcu_spec. Throws link::LinkError.
std::unique_ptr<link::Transport> open_rig_transport(const std::string& mcu_spec, const link::LinkOptions& options);

// The in-process MCU as a Transport (virtual clock driven by set_mcu_time_us).
// Throws link::LinkError(kNotImplemented) if this build has no host board.
std::unique_ptr<link::Transport> make_in_process_mcu(uint32_t boot_counter);

}  // namespace nmpcm::rig
