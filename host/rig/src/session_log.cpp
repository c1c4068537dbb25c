#include "session_log.hpp"

#include <algorithm>

#include "nmpcm/rig/session_options.hpp"
#include "nmpcm/rig/wire_records.hpp"
#include "nmpcm/sim/quad_plant.hpp"
#include "nmpcm/sim/scenario.hpp"

namespace nmpcm::rig {

namespace proto = nmpcm::protocol;

nmpcm_lcm::truth_t truth_record(const sim::PlantTruth& truth, const sim::ReferenceSample& ref,
                                int64_t utime, long k) {
  nmpcm_lcm::truth_t te{};
  te.utime = utime;
  te.tick = static_cast<int32_t>(k);
  std::copy(truth.x, truth.x + 12, te.state);
  std::copy(truth.rotor_radps, truth.rotor_radps + 4, te.rotor_radps);
  te.ref_mode = static_cast<int8_t>(ref.mode);
  std::copy(ref.pos_W_m, ref.pos_W_m + 3, te.ref_pos_W_m);
  te.ref_yaw_rad = ref.yaw_rad;
  te.ref_att_rad[0] = ref.att_rad[0];
  te.ref_att_rad[1] = ref.att_rad[1];
  return te;
}

nmpcm_lcm::sensor_frame_t sensor_frame_record(const proto::SensorFrame& sf, int64_t utime) {
  nmpcm_lcm::sensor_frame_t se{};
  se.utime = utime;
  to_record(sf, &se);
  return se;
}

void SessionLog::open(const std::string& path, bool record_wire) {
  try {
    rec_ = std::make_unique<Recorder>(path);
  } catch (const LogError& e) {
    throw SessionError(e.what());
  }
  record_wire_ = record_wire;
  rec_->set_holding(true);  // until the manifest is written
}

void SessionLog::reserve_ticks(size_t ticks) {
  log_.truth.reserve(ticks);
  log_.sensors.reserve(ticks);
  log_.commands.reserve(ticks);
  log_.timing.reserve(ticks);
}

void SessionLog::wire(const char* channel, const uint8_t* data, size_t n) {
  if (rec_ && record_wire_) rec_->write_wire(channel, now_us, data, n);
}

void SessionLog::manifest(const nmpcm_lcm::manifest_t& m) {
  rec_->set_holding(false);
  rec_->write(kChManifest, 0, m);
  rec_->release_held();
  log_.manifest = m;
  log_.has_manifest = true;
}

void SessionLog::truth(const nmpcm_lcm::truth_t& t) {
  rec_->write(kChTruth, now_us, t);
  log_.truth.push_back(t);
}

void SessionLog::sensor(const proto::SensorFrame& sf) {
  const nmpcm_lcm::sensor_frame_t se = sensor_frame_record(sf, now_us);
  rec_->write(kChSensor, now_us, se);
  log_.sensors.push_back(se);
}

void SessionLog::command(const nmpcm_lcm::motor_command_t& ce, const nmpcm_lcm::timing_t& tt) {
  rec_->write(kChCommand, now_us, ce);
  log_.commands.push_back(ce);
  rec_->write(kChTiming, now_us, tt);
  log_.timing.push_back(tt);
}

void SessionLog::status(const proto::Status& s) {
  nmpcm_lcm::status_t e{};
  e.utime = now_us;
  to_record(s, &e);
  if (rec_) rec_->write(kChStatus, now_us, e);
  log_.status.push_back(e);
}

namespace {
template <class Record, class Msg>
Record record_of(const Msg& m, int64_t utime) {
  Record r{};
  r.utime = utime;
  to_record(m, &r);
  return r;
}
}  // namespace

void SessionLog::trajectory_begin(const proto::TrajectoryBegin& m) {
  const auto r = record_of<nmpcm_lcm::trajectory_begin_t>(m, now_us);
  if (rec_) rec_->write(kChTrajBegin, now_us, r);
  log_.traj_begins.push_back(r);
}

void SessionLog::trajectory_segment(const proto::TrajectorySegment& m) {
  const auto r = record_of<nmpcm_lcm::trajectory_segment_t>(m, now_us);
  if (rec_) rec_->write(kChTrajSegment, now_us, r);
  log_.traj_segments.push_back(r);
}

void SessionLog::trajectory_ack(const proto::TrajectoryAck& m) {
  const auto r = record_of<nmpcm_lcm::trajectory_ack_t>(m, now_us);
  if (rec_) rec_->write(kChTrajAck, now_us, r);
  log_.traj_acks.push_back(r);
}

void SessionLog::mcu_reset(const nmpcm_lcm::mcu_reset_t& e) {
  if (rec_) rec_->write(kChMcuReset, e.utime, e);
  log_.mcu_resets.push_back(e);
}

void SessionLog::reliability(const nmpcm_lcm::reliability_t& r) {
  rec_->write(kChReliability, now_us, r);
  log_.reliability = r;
  log_.has_reliability = true;
}

void SessionLog::end(const nmpcm_lcm::session_end_t& e) {
  rec_->write(kChSessionEnd, now_us, e);
  rec_->close();
  log_.end = e;
  log_.has_end = true;
}

}  // namespace nmpcm::rig
