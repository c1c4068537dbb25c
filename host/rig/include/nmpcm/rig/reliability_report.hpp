// The report's reliability keys from what the log records (docs/reliability.md):
// "faults" and "interrupted" from the NMPCM_RELIABILITY event (and the last
// NMPCM_STATUS), "mcu_resets" from it and the NMPCM_MCU_RESET events. The live
// session and replay --report both go through these functions, so the figures
// are the same by construction.
#pragma once

#include <vector>

#include <nlohmann/json.hpp>

#include "nmpcm_lcm/mcu_reset_t.hpp"
#include "nmpcm_lcm/reliability_t.hpp"
#include "nmpcm_lcm/status_t.hpp"

namespace nmpcm::rig {

// report.json "faults": {spec, seed, injected{up, down, disconnects, mcu_resets, ...} | null,
// detected{rig, timeouts, resends, held_ticks, max_held_streak, stale_commands,
// mcu_last_status}, reconciled{...}} (only with a fault layer).
// last_status: the MCU's last Status, or nullptr.
nlohmann::json faults_report(const nmpcm_lcm::reliability_t& rec,
                             const nmpcm_lcm::status_t* last_status);

// report.json "mcu_resets": {policy, count, stopped, ticks_without_control,
// sim_time_without_control_s, events: [{tick, t_s, detected_by, old_boot_counter,
// new_boot_counter, last_controlled_tick, first_controlled_tick, ticks_without_control,
// sim_time_without_control_s, action}]} (rehandshake_wall_s, a wall-clock figure, is in
// the log only).
nlohmann::json mcu_resets_report(const nmpcm_lcm::reliability_t& rec,
                                 const std::vector<nmpcm_lcm::mcu_reset_t>& resets);

}  // namespace nmpcm::rig
