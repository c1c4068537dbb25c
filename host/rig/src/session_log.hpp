// What a session records: the LCM log (Recorder) and, beside it, the decoded
// events the report is computed from (RunLog, wire bytes not kept). Every event
// is stamped with the session's simulation time now_us. Private to host/rig.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "nmpcm/protocol/messages.hpp"
#include "nmpcm/rig/recorder.hpp"

namespace nmpcm::sim {
struct PlantTruth;
struct ReferenceSample;
}  // namespace nmpcm::sim

namespace nmpcm::rig {

class SessionLog {
 public:
  // Creates OUT/run.lcm; throws SessionError if it cannot. Events are held until
  // the manifest is written (it needs the HelloAck, and it is the first event).
  void open(const std::string& path, bool record_wire);
  bool is_open() const { return rec_ != nullptr; }
  Recorder& recorder() { return *rec_; }
  const RunLog& run_log() const { return log_; }
  // The real-time loop appends without allocating: its event vectors sized for the run.
  void reserve_ticks(size_t ticks);

  int64_t now_us = 0;  // [us] simulation time: every event's timestamp

  void wire(const char* channel, const uint8_t* data, size_t n);  // if recording wire bytes
  void manifest(const nmpcm_lcm::manifest_t& m);  // the first event; releases the held ones
  void truth(const nmpcm_lcm::truth_t& t);
  void sensor(const protocol::SensorFrame& sf);
  void command(const nmpcm_lcm::motor_command_t& ce, const nmpcm_lcm::timing_t& tt);
  void status(const protocol::Status& s);
  // The trajectory upload: each message as sent (every try), each answer as received.
  void trajectory_begin(const protocol::TrajectoryBegin& m);
  void trajectory_segment(const protocol::TrajectorySegment& m);
  void trajectory_ack(const protocol::TrajectoryAck& m);
  void mcu_reset(const nmpcm_lcm::mcu_reset_t& e);
  void reliability(const nmpcm_lcm::reliability_t& r);
  // The last event; closes the log.
  void end(const nmpcm_lcm::session_end_t& e);

 private:
  std::unique_ptr<Recorder> rec_;
  RunLog log_;
  bool record_wire_ = true;
};

// The log's record of the plant's truth and the reference at tick k.
nmpcm_lcm::truth_t truth_record(const sim::PlantTruth& truth, const sim::ReferenceSample& ref,
                                int64_t utime, long k);
// The log's record of a SensorFrame sent at utime: every wire field, as sent.
nmpcm_lcm::sensor_frame_t sensor_frame_record(const protocol::SensorFrame& sf, int64_t utime);

}  // namespace nmpcm::rig
