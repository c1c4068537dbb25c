// The rig's reliability accounting (docs/reliability.md, "Rig behaviour under
// faults"): the FaultLayer on a session's link, the lockstep timeout policy's
// counters, and the report.json "faults" object that reconciles what the layer
// injected with what each side detected.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "nmpcm/faults/fault_layer.hpp"
#include "nmpcm/link/transport.hpp"
#include "nmpcm/protocol/codec.hpp"
#include "nmpcm_lcm/reliability_t.hpp"

namespace nmpcm::rig {

// What the lockstep loop did about missing answers.
struct LockstepCounters {
  uint64_t timeouts = 0;         // [-] waits for an answer that ended without it
  uint64_t resends = 0;          // [-] SensorFrames sent again (same bytes, same seq)
  uint64_t held_ticks = 0;       // [-] ticks that reused the last command
  uint64_t max_held_streak = 0;  // [-] longest run of held ticks
  uint64_t stale_commands =
      0;  // [-] MotorCommands answering an older SensorFrame (late or duplicated)
};

// Wraps transport in a FaultLayer for spec (seeded with rig_seed unless the spec
// has "seed:N"). Returns the layer (owned by the returned transport).
faults::FaultLayer* wrap_with_faults(std::unique_ptr<link::Transport>& transport,
                                     faults::FaultSpec spec, uint64_t rig_seed);

// The NMPCM_RELIABILITY event: the layer's counters (layer may be nullptr: no
// faults), the rig decoder's, the policy's. The report's "faults" object is
// computed from it (reliability_report.hpp: faults_report). The interrupt and
// reset fields are the caller's to fill.
nmpcm_lcm::reliability_t reliability_record(const faults::FaultLayer* layer,
                                            const protocol::DecoderStats& rig_decoder,
                                            uint64_t unexpected_frames,
                                            const LockstepCounters& lockstep);

}  // namespace nmpcm::rig
