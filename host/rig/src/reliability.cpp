#include "nmpcm/rig/reliability.hpp"

#include <set>

#include "nmpcm/faults/fault_report.hpp"

namespace nmpcm::rig {

namespace proto = nmpcm::protocol;

faults::FaultLayer* wrap_with_faults(std::unique_ptr<link::Transport>& transport, const std::string& spec_text,
                                     uint64_t rig_seed) {
  if (spec_text.empty()) return nullptr;
  faults::FaultSpec spec = faults::parse_fault_spec(spec_text);
  if (!spec.seed_given) spec.seed = rig_seed;
  auto layer = std::make_unique<faults::FaultLayer>(std::move(transport), spec);
  faults::FaultLayer* raw = layer.get();
  transport = std::move(layer);
  return raw;
}

nlohmann::json faults_report(const faults::FaultLayer* layer, const proto::DecoderStats& st,
                             uint64_t unexpected_frames, const LockstepCounters& ls,
                             const nmpcm_lcm::status_t* last_status) {
  nlohmann::json j;
  nlohmann::json detected;
  // Rig side (downlink receiver).
  detected["rig"] = {{"frames_ok", st.frames_ok},
                     {"crc_errors", st.dropped_for(proto::DropReason::kBadCrc)},
                     {"drops", st.dropped_total()},
                     {"unexpected", unexpected_frames}};
  for (int r = 0; r < static_cast<int>(proto::DropReason::kCount); ++r) {
    detected["rig"]["drops_by_reason"].push_back(st.dropped[r]);
  }
  detected["timeouts"] = ls.timeouts;
  detected["resends"] = ls.resends;
  detected["held_ticks"] = ls.held_ticks;
  detected["max_held_streak"] = ls.max_held_streak;
  detected["stale_commands"] = ls.stale_commands;
  // MCU side (uplink receiver), from its last Status (sent periodically, so it may
  // lag the end of the run by up to one Status period).
  if (last_status) {
    detected["mcu_last_status"] = {{"utime", last_status->utime},
                                   {"frames_ok", last_status->frames_ok},
                                   {"crc_errors", last_status->crc_errors},
                                   {"decode_errors", last_status->decode_errors},
                                   {"boot_counter", last_status->boot_counter}};
  } else {
    detected["mcu_last_status"] = nullptr;
  }
  j["detected"] = detected;
  if (!layer) {
    j["spec"] = "";
    j["injected"] = nullptr;
    return j;
  }
  const nlohmann::json inj = faults::fault_report_json(*layer);
  j["spec"] = inj["spec"];
  j["seed"] = inj["seed"];
  j["injected"] = inj;
  // Downlink: every frame the layer let through unaltered reaches the rig's
  // decoder intact; every altered one is dropped by it (CRC, COBS or length).
  const faults::FaultCounters& c = layer->counters();
  const int d = static_cast<int>(faults::Direction::kDown);
  // Distinct altered frames: a frame both corrupted and hit by a burst counts once.
  std::set<uint64_t> altered_frames;
  for (const faults::FaultEvent& e : layer->events()) {
    if (e.direction == faults::Direction::kDown &&
        (e.kind == faults::FaultEvent::Kind::kCorrupt || e.kind == faults::FaultEvent::Kind::kBurst)) {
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
  const uint64_t altered_down = altered_frames.size();
  const uint64_t expected_ok = c.frames[d] - c.dropped[d] - altered_down + c.duplicated[d] - altered_dups;
  j["reconciled"] = {
      {"down_frames_expected_ok", expected_ok},
      {"down_frames_ok", st.frames_ok},
      {"down_altered", altered_down},
      {"down_detected_drops", st.dropped_total()},
      // An altered frame the decoder accepted would make frames_ok exceed the
      // expectation; a bit flip that makes a 0x00 splits a frame into two drops.
      {"undetected", st.frames_ok > expected_ok ? st.frames_ok - expected_ok : 0},
      {"ok", st.frames_ok == expected_ok && st.dropped_total() >= altered_down}};
  return j;
}

}  // namespace nmpcm::rig
