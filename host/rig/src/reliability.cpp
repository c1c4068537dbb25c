#include "nmpcm/rig/reliability.hpp"

#include <set>

namespace nmpcm::rig {

namespace proto = nmpcm::protocol;

faults::FaultLayer* wrap_with_faults(std::unique_ptr<link::Transport>& transport,
                                     faults::FaultSpec spec, uint64_t rig_seed) {
  if (!spec.seed_given) spec.seed = rig_seed;
  auto layer = std::make_unique<faults::FaultLayer>(std::move(transport), spec);
  faults::FaultLayer* raw = layer.get();
  transport = std::move(layer);
  return raw;
}

nmpcm_lcm::reliability_t reliability_record(const faults::FaultLayer* layer,
                                            const proto::DecoderStats& st,
                                            uint64_t unexpected_frames,
                                            const LockstepCounters& ls) {
  nmpcm_lcm::reliability_t r{};
  r.n_drop_reasons = static_cast<int32_t>(proto::DropReason::kCount);
  for (int i = 0; i < r.n_drop_reasons; ++i) r.rig_drops_by_reason.push_back(st.dropped[i]);
  r.rig_frames_ok = st.frames_ok;
  r.rig_unexpected = static_cast<int64_t>(unexpected_frames);
  r.timeouts = static_cast<int64_t>(ls.timeouts);
  r.resends = static_cast<int64_t>(ls.resends);
  r.held_ticks = static_cast<int64_t>(ls.held_ticks);
  r.max_held_streak = static_cast<int64_t>(ls.max_held_streak);
  r.stale_commands = static_cast<int64_t>(ls.stale_commands);
  if (!layer) return r;
  r.has_fault_layer = 1;
  r.fault_spec = layer->spec().text;
  r.fault_seed = static_cast<int64_t>(layer->spec().seed);
  const faults::FaultCounters& c = layer->counters();
  for (int d = 0; d < 2; ++d) {
    r.frames[d] = static_cast<int64_t>(c.frames[d]);
    r.dropped[d] = static_cast<int64_t>(c.dropped[d]);
    r.corrupted[d] = static_cast<int64_t>(c.corrupted[d]);
    r.duplicated[d] = static_cast<int64_t>(c.duplicated[d]);
    r.delayed[d] = static_cast<int64_t>(c.delayed[d]);
    r.bursts[d] = static_cast<int64_t>(c.bursts[d]);
    r.burst_bytes[d] = static_cast<int64_t>(c.burst_bytes[d]);
    r.frames_hit_by_burst[d] = static_cast<int64_t>(c.frames_hit_by_burst[d]);
  }
  r.disconnects = static_cast<int32_t>(c.disconnects);
  r.mcu_resets_injected = static_cast<int32_t>(c.mcu_resets);
  r.mcu_resets_unsupported = static_cast<int32_t>(c.mcu_resets_unsupported);
  // Distinct altered downlink frames: a frame both corrupted and hit by a burst counts once.
  std::set<uint64_t> altered_frames;
  for (const faults::FaultEvent& e : layer->events()) {
    if (e.direction == faults::Direction::kDown && (e.kind == faults::FaultEvent::Kind::kCorrupt ||
                                                    e.kind == faults::FaultEvent::Kind::kBurst)) {
      altered_frames.insert(e.frame_index);
    }
  }
  uint64_t altered_dups = 0;  // a duplicated altered frame is dropped twice
  for (const faults::FaultEvent& e : layer->events()) {
    if (e.direction == faults::Direction::kDown && e.kind == faults::FaultEvent::Kind::kDup &&
        altered_frames.count(e.frame_index) != 0) {
      ++altered_dups;
    }
  }
  r.down_altered_frames = static_cast<int64_t>(altered_frames.size());
  r.down_altered_dups = static_cast<int64_t>(altered_dups);
  return r;
}

}  // namespace nmpcm::rig
