// What the fault layer injected, as JSON for the rig's report.json ("faults" object):
// {"spec", "seed", "up": {...}, "down": {...}, "disconnects", "mcu_resets",
//  "mcu_resets_unsupported"}; per direction: frames, dropped, corrupted, duplicated,
// delayed, bursts, burst_bytes, frames_hit_by_burst, altered (corrupted + hit by a burst:
// each must show up as a decoder drop on the receiving side).
#pragma once

#include <nlohmann/json.hpp>

#include "nmpcm/faults/fault_layer.hpp"

namespace nmpcm::faults {

inline nlohmann::json fault_report_json(const FaultLayer& layer) {
  const FaultCounters& c = layer.counters();
  nlohmann::json j;
  j["spec"] = layer.spec().text;
  j["seed"] = layer.spec().seed;
  for (int d = 0; d < kDirections; ++d) {
    const Direction dir = static_cast<Direction>(d);
    j[direction_name(dir)] = {
        {"frames", c.frames[d]},           {"dropped", c.dropped[d]},
        {"corrupted", c.corrupted[d]},     {"duplicated", c.duplicated[d]},
        {"delayed", c.delayed[d]},         {"bursts", c.bursts[d]},
        {"burst_bytes", c.burst_bytes[d]}, {"frames_hit_by_burst", c.frames_hit_by_burst[d]},
        {"altered", c.altered(dir)}};
  }
  j["disconnects"] = c.disconnects;
  j["mcu_resets"] = c.mcu_resets;
  j["mcu_resets_unsupported"] = c.mcu_resets_unsupported;
  return j;
}

}  // namespace nmpcm::faults
