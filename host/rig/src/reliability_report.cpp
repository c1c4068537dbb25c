#include "nmpcm/rig/reliability_report.hpp"

namespace nmpcm::rig {

namespace {

const char* kDirNames[2] = {"up", "down"};

}  // namespace

nlohmann::json faults_report(const nmpcm_lcm::reliability_t& r,
                             const nmpcm_lcm::status_t* last_status) {
  nlohmann::json j;
  nlohmann::json detected;
  // Rig side (downlink receiver).
  int64_t drops = 0;
  for (int64_t d : r.rig_drops_by_reason) drops += d;
  const int64_t crc =
      r.rig_drops_by_reason.empty() ? 0 : r.rig_drops_by_reason[0];  // DropReason::kBadCrc
  detected["rig"] = {{"frames_ok", r.rig_frames_ok},
                     {"crc_errors", crc},
                     {"drops", drops},
                     {"unexpected", r.rig_unexpected}};
  detected["rig"]["drops_by_reason"] = r.rig_drops_by_reason;
  detected["timeouts"] = r.timeouts;
  detected["resends"] = r.resends;
  detected["held_ticks"] = r.held_ticks;
  detected["max_held_streak"] = r.max_held_streak;
  detected["stale_commands"] = r.stale_commands;
  // MCU side (uplink receiver), from its last Status (sent periodically, so it may
  // lag the end of the run by up to one Status period; after an MCU reset its
  // counters start again from 0).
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
  if (!r.has_fault_layer) {
    j["spec"] = "";
    j["injected"] = nullptr;
    return j;
  }
  nlohmann::json inj;
  inj["spec"] = r.fault_spec;
  inj["seed"] = r.fault_seed;
  for (int d = 0; d < 2; ++d) {
    inj[kDirNames[d]] = {{"frames", r.frames[d]},
                         {"dropped", r.dropped[d]},
                         {"corrupted", r.corrupted[d]},
                         {"duplicated", r.duplicated[d]},
                         {"delayed", r.delayed[d]},
                         {"bursts", r.bursts[d]},
                         {"burst_bytes", r.burst_bytes[d]},
                         {"frames_hit_by_burst", r.frames_hit_by_burst[d]},
                         {"altered", r.corrupted[d] + r.frames_hit_by_burst[d]}};
  }
  inj["disconnects"] = r.disconnects;
  inj["mcu_resets"] = r.mcu_resets_injected;
  inj["mcu_resets_unsupported"] = r.mcu_resets_unsupported;
  j["spec"] = r.fault_spec;
  j["seed"] = r.fault_seed;
  j["injected"] = inj;
  // Downlink: every frame the layer let through unaltered reaches the rig's
  // decoder intact; every altered one is dropped by it (CRC, COBS or length).
  const int64_t expected_ok =
      r.frames[1] - r.dropped[1] - r.down_altered_frames + r.duplicated[1] - r.down_altered_dups;
  j["reconciled"] = {
      {"down_frames_expected_ok", expected_ok},
      {"down_frames_ok", r.rig_frames_ok},
      {"down_altered", r.down_altered_frames},
      {"down_detected_drops", drops},
      // An altered frame the decoder accepted would make frames_ok exceed the
      // expectation; a bit flip that makes a 0x00 splits a frame into two drops.
      {"undetected", r.rig_frames_ok > expected_ok ? r.rig_frames_ok - expected_ok : 0},
      {"ok", r.rig_frames_ok == expected_ok && drops >= r.down_altered_frames}};
  return j;
}

nlohmann::json mcu_resets_report(const nmpcm_lcm::reliability_t& rec,
                                 const std::vector<nmpcm_lcm::mcu_reset_t>& resets) {
  nlohmann::json j;
  j["policy"] = rec.on_reset;
  j["count"] = rec.mcu_resets_detected;
  j["stopped"] = rec.stopped_on_reset != 0;
  int64_t ticks = 0;
  double sim_s = 0;
  nlohmann::json events = nlohmann::json::array();
  for (const auto& e : resets) {
    ticks += e.ticks_without_control;
    sim_s += e.sim_time_without_control_s;
    events.push_back({{"tick", e.tick},
                      {"t_s", static_cast<double>(e.utime) * 1e-6},
                      {"detected_by", e.detected_by},
                      {"old_boot_counter", e.old_boot_counter},
                      {"new_boot_counter", e.new_boot_counter},
                      {"last_controlled_tick", e.last_controlled_tick},
                      {"first_controlled_tick", e.first_controlled_tick},
                      {"ticks_without_control", e.ticks_without_control},
                      {"sim_time_without_control_s", e.sim_time_without_control_s},
                      {"action", e.action}});
  }
  j["ticks_without_control"] = ticks;
  j["sim_time_without_control_s"] = sim_s;
  j["events"] = events;
  return j;
}

}  // namespace nmpcm::rig
