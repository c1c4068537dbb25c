// The rig's recording: an LCM log (lcm::LogFile, file only, never multicast)
// with one channel per kind of event. Channel names, types and the timestamp
// each event carries are listed in docs/rig.md; every event timestamp is the
// simulation time in microseconds (lockstep logs are then independent of the
// host clock and lcm-logplayer plays them back at simulated speed).
#pragma once

#include <lcm/lcm-cpp.hpp>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "nmpcm_lcm/manifest_t.hpp"
#include "nmpcm_lcm/mcu_reset_t.hpp"
#include "nmpcm_lcm/motor_command_t.hpp"
#include "nmpcm_lcm/reliability_t.hpp"
#include "nmpcm_lcm/sensor_frame_t.hpp"
#include "nmpcm_lcm/session_end_t.hpp"
#include "nmpcm_lcm/status_t.hpp"
#include "nmpcm_lcm/timing_t.hpp"
#include "nmpcm_lcm/trajectory_ack_t.hpp"
#include "nmpcm_lcm/trajectory_begin_t.hpp"
#include "nmpcm_lcm/trajectory_segment_t.hpp"
#include "nmpcm_lcm/truth_t.hpp"
#include "nmpcm_lcm/wire_bytes_t.hpp"

namespace nmpcm::rig {

// Version of the recording layout (channels + LCM types). Bumped on any change.
// 2: NMPCM_RELIABILITY (faults, interrupted, resets) and NMPCM_MCU_RESET.
// 4: NMPCM_TRAJ_BEGIN / NMPCM_TRAJ_SEGMENT / NMPCM_TRAJ_ACK (the trajectory upload).
inline constexpr int32_t kLogFormat = 4;

// Channel names.
inline constexpr const char* kChManifest = "NMPCM_MANIFEST";
inline constexpr const char* kChTruth = "NMPCM_TRUTH";
inline constexpr const char* kChSensor = "NMPCM_SENSOR";
inline constexpr const char* kChCommand = "NMPCM_COMMAND";
inline constexpr const char* kChStatus = "NMPCM_STATUS";
inline constexpr const char* kChTiming = "NMPCM_TIMING";
inline constexpr const char* kChWireTx = "NMPCM_WIRE_TX";  // host -> MCU
inline constexpr const char* kChWireRx = "NMPCM_WIRE_RX";  // MCU -> host
inline constexpr const char* kChSessionEnd = "NMPCM_SESSION_END";
inline constexpr const char* kChReliability = "NMPCM_RELIABILITY";  // once, before the session end
inline constexpr const char* kChMcuReset = "NMPCM_MCU_RESET";       // one per detected MCU reset
// The trajectory upload at each arming (every try, as sent) and the firmware's answers.
inline constexpr const char* kChTrajBegin = "NMPCM_TRAJ_BEGIN";
inline constexpr const char* kChTrajSegment = "NMPCM_TRAJ_SEGMENT";
inline constexpr const char* kChTrajAck = "NMPCM_TRAJ_ACK";

// Thrown when a log cannot be written or read; what() names the file.
class LogError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Writes events to an LCM log file. Not thread-safe (one session loop).
class Recorder {
 public:
  // Creates (truncates) the log at path. Throws LogError if it cannot.
  explicit Recorder(const std::string& path);

  // Appends one LCM message on channel with event timestamp utime_us.
  template <class LcmMsg>
  void write(const char* channel, int64_t utime_us, const LcmMsg& msg) {
    const int n = msg.getEncodedSize();
    buffer_.resize(static_cast<size_t>(n));
    if (msg.encode(buffer_.data(), 0, n) != n)
      throw LogError("recorder: LCM encode failed on " + std::string(channel));
    write_raw(channel, utime_us, buffer_.data(), n);
  }

  // Appends raw wire bytes on kChWireTx / kChWireRx.
  void write_wire(const char* channel, int64_t utime_us, const uint8_t* data, size_t n);

  // While holding, events are kept in memory instead of written; release_held()
  // writes them in order after whatever was written meanwhile. The session holds
  // the handshake's events so that the manifest (which needs the HelloAck) is
  // the first event of every log.
  void set_holding(bool holding) { holding_ = holding; }
  void release_held();

  // Pushes buffered events to the file (also done every kFlushEvery events).
  void flush();
  static constexpr int64_t kFlushEvery = 256;
  // ... and at least every kFlushEveryMs of wall time: after a SIGKILL the log is
  // readable up to its last flush, at most this old.
  static constexpr int64_t kFlushEveryMs = 100;

  // Flushes and closes; further writes throw.
  void close();

  // Writer thread (the real-time loop): from now on write() only encodes the event
  // into a preallocated ring buffer (capacity_bytes; no allocation, no file I/O in
  // the caller), and a thread of normal priority, on any CPU, writes the events in
  // order and flushes them every kFlushEveryMs. A full ring makes write() wait for
  // the writer (counted in ring_waits()). stop_writer_thread() (also close() and
  // the destructor) drains the ring and joins. The log is byte-identical to a
  // synchronous recording.
  void start_writer_thread(size_t capacity_bytes = size_t{4} << 20);
  void stop_writer_thread();
  bool writer_thread_running() const { return writer_.joinable(); }
  uint64_t ring_waits() const { return ring_waits_; }
  ~Recorder();
  Recorder(const Recorder&) = delete;
  Recorder& operator=(const Recorder&) = delete;

  // Path of the log.
  const std::string& path() const { return path_; }
  // Events written so far.
  int64_t events() const { return events_; }

 private:
  void write_raw(const char* channel, int64_t utime_us, const void* data, int n);
  void write_event(const char* channel, int64_t utime_us, const void* data, int n);
  void ring_put(uint64_t pos, const void* data, size_t n);
  void ring_get(uint64_t pos, void* out, size_t n) const;
  void writer_loop();
  std::string path_;
  std::unique_ptr<lcm::LogFile> log_;
  std::vector<uint8_t> buffer_;
  nmpcm_lcm::wire_bytes_t wire_;
  std::atomic<int64_t> events_{0};  // written by the writer thread while it runs
  std::chrono::steady_clock::time_point last_flush_ = std::chrono::steady_clock::now();
  struct Held {
    std::string channel;
    int64_t utime_us;
    std::vector<uint8_t> data;
  };
  bool holding_ = false;
  std::vector<Held> held_;
  // Writer thread: single producer (the session), single consumer (writer_).
  std::unique_ptr<uint8_t[]> ring_;
  size_t ring_size_ = 0;
  std::atomic<uint64_t> head_{0};  // bytes produced (published with release)
  std::atomic<uint64_t> tail_{0};  // bytes consumed
  std::atomic<bool> stop_{false};
  std::thread writer_;
  std::mutex wake_mutex_;
  std::condition_variable wake_;
  std::exception_ptr writer_error_;
  uint64_t ring_waits_ = 0;
};

// Everything a log holds, decoded, in file order per channel.
struct RunLog {
  bool has_manifest = false;
  nmpcm_lcm::manifest_t manifest;
  std::vector<nmpcm_lcm::truth_t> truth;
  std::vector<nmpcm_lcm::sensor_frame_t> sensors;
  std::vector<nmpcm_lcm::motor_command_t> commands;
  std::vector<nmpcm_lcm::status_t> status;
  std::vector<nmpcm_lcm::timing_t> timing;
  std::vector<nmpcm_lcm::wire_bytes_t> wire_tx;
  std::vector<nmpcm_lcm::wire_bytes_t> wire_rx;
  std::vector<nmpcm_lcm::mcu_reset_t> mcu_resets;
  std::vector<nmpcm_lcm::trajectory_begin_t> traj_begins;
  std::vector<nmpcm_lcm::trajectory_segment_t> traj_segments;
  std::vector<nmpcm_lcm::trajectory_ack_t> traj_acks;
  bool has_reliability = false;
  nmpcm_lcm::reliability_t reliability;
  bool has_end = false;
  nmpcm_lcm::session_end_t end;
  int64_t events = 0;          // all events read
  int64_t unknown_events = 0;  // events on channels this rig does not know
};

// Reads a whole log. Throws LogError if the file cannot be read, an event does
// not decode, or the manifest is missing.
RunLog read_log(const std::string& path);

// Checks that the log was written with this rig's protocol schema and log
// format; returns an empty string if so, else a message naming both versions.
std::string check_log_compatible(const RunLog& log);

}  // namespace nmpcm::rig
