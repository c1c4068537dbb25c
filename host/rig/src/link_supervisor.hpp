// The session's side of the link (private to host/rig): it owns the transport,
// the frame codec and everything the link protocol asks of the rig —
// handshake (Hello -> HelloAck), arming (Config -> ConfigAck), the clock
// offset's Pings, the timeout policy of each tick (resend the same frame up to
// K times, then hold the last command up to L ticks, then abort) and MCU
// resets (detection, re-handshake and re-arming or a clean stop, the gap
// without control recorded). Every failure is a SessionError naming what to
// check; the session writes the log's end record when it sees one.
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "nmpcm/faults/fault_layer.hpp"
#include "nmpcm/link/transport.hpp"
#include "nmpcm/protocol/codec.hpp"
#include "nmpcm/rig/realtime.hpp"
#include "nmpcm/rig/reliability.hpp"
#include "nmpcm/rig/session_options.hpp"
#include "nmpcm/sim/trajectory.hpp"
#include "session_log.hpp"

namespace nmpcm::rig {

// MCU-reset detection (docs/reliability.md, "MCU reset mid-run"): what the
// answers and Status frames since the last arming showed, and the open gap.
struct ResetWatch {
  bool armed_expected = false;   // armed by the session and no reset since
  uint32_t boot_counter = 0;     // of the last HelloAck
  bool by_status = false;        // a Status with another boot counter, or its uptime went back
  bool by_command = false;       // an unarmed answer without failsafe, or the MCU clock went back
  bool clock_went_back = false;  // the MCU's clock (Status uptime, MotorCommand t_rx) went back
  bool have_status_uptime = false;
  uint64_t last_status_uptime_us = 0;
  bool have_cmd_rx = false;
  uint64_t last_cmd_rx_us = 0;
  long last_controlled_tick = -1;  // last tick answered by an armed MCU
  bool gap_open = false;
  long gap_start = 0;             // first tick of the open gap
  nmpcm_lcm::mcu_reset_t open{};  // the open gap's event
  int detected = 0;               // resets detected

  void on_status(const protocol::Status& s);
  void on_command(const protocol::MotorCommand& m);
  // True when an answer or a Status since the last arming showed a reset.
  bool seen() const { return armed_expected && (by_status || by_command); }
  // A fresh arming: nothing seen yet, the MCU's clocks start over.
  void armed();
  // An armed answer to tick k that no reset sign came with.
  bool controlled(const protocol::MotorCommand& m) const {
    return (m.flags & protocol::kFlagArmed) != 0 && !by_command && !by_status;
  }
};

// What the MCU answered to a lockstep tick's SensorFrame.
struct TickAnswer {
  protocol::MotorCommand command{};  // the answer, or the held last command
  bool answered = false;             // false: held (timeout policy)
  std::chrono::steady_clock::time_point t_sent, t_rx;
};

class LinkSupervisor {
 public:
  using Clock = std::chrono::steady_clock;

  LinkSupervisor(const SessionOptions& options, SessionLog& log) : opt_(options), log_(log) {}

  // Opens options.mcu (or the test's transport factory), wrapped in the --fault layer.
  void open(uint64_t seed, bool realtime);
  link::Transport& transport() { return *transport_; }
  const link::Transport& transport() const { return *transport_; }
  bool virtual_clock() const { return transport_->has_virtual_clock(); }
  // Starts the clocks: each try of a tick's frame waits at most a share of the
  // firmware's sensor timeout (byte links), so that K resends and the next frame
  // reach the MCU before its failsafe latches.
  void start(Clock::time_point wall_start, uint16_t sensor_timeout_ms, int64_t period_us);
  std::chrono::milliseconds tick_wait() const { return tick_wait_; }
  const HostClock& host_clock() const { return host_clock_; }
  LatencyAccount& account() { return *account_; }

  // The session's first Hello -> HelloAck: who is there, and its boot counter.
  void first_handshake();
  bool have_hello_ack() const { return have_hello_ack_; }
  const protocol::HelloAck& hello_ack() const { return hello_ack_; }
  // Config -> ConfigAck, accepted; the session armed. cfg is kept for the
  // re-arming after a reset (each send with a fresh config_id).
  void arm(const protocol::Config& cfg, const std::string& what);
  // The trajectory uploaded before every arming (the first and each re-arming); without
  // one nothing is uploaded and the frames carry setpoints.
  void set_trajectory(const sim::TrajectoryUpload& up) {
    traj_ = up;
    have_traj_ = true;
  }
  // The MCU's clock is a crystal beside the host's (false: QEMU's virtual time).
  void set_steady_clock(bool steady) { account_->set_steady_clock(steady); }
  // Clock offset of a byte link from a burst of 8 Pings (first id given).
  void ping_burst(uint32_t first_id);

  // Lockstep tick k: sends its frame and waits for the answer under the timeout policy.
  TickAnswer exchange(const protocol::SensorFrame& sf, long k);
  // Lockstep, after tick k's command: a Ping every 5 ticks keeps the clock offset
  // (and its drift) current on a byte link.
  void ping_if_due(long k) {
    if (!virtual_clock() && k % 5 == 4) ping_once(static_cast<uint32_t>(100 + k), k);
  }
  // Lockstep, after tick k's physics: an MCU reset seen on the way is handled
  // (re-handshake; re-arm or stop).
  void after_tick(long k);
  // The round trip of the last Ping since the previous call (0: none) [us].
  double take_ping_rtt_us();

  // Real time: the loop that MotorCommands and Pongs go to while it runs.
  void attach_realtime(RealtimeLoop* loop) { rt_loop_ = loop; }
  // Real time: reads for at most timeout and dispatches what arrived.
  void poll(std::chrono::microseconds timeout);
  // Real time: the in-process MCU's clock is the host clock (set before each write and read).
  void set_realtime_mcu_clock();
  template <class Msg>
  void send(const Msg& m);
  // Real time, before tick k's frame: an MCU reset seen is handled.
  void before_realtime_tick(long k) {
    if (!stopped_on_reset_) check_reset(k);
  }

  // --on-reset stop ended the run; stop_message() says where.
  bool stopped_on_reset() const { return stopped_on_reset_; }
  const std::string& stop_message() const { return stop_message_; }
  // The reset whose gap is still open ends with the run (end_tick: the first tick not run).
  void close_open_gap(long end_tick) { close_reset_gap(-1, end_tick); }
  int reconnects() const { return reconnects_; }
  void add_timeouts(uint64_t n) { timeouts_ += n; }

  // The counters of the log's end: frames, CRC errors, drops, timeouts.
  void fill_end(nmpcm_lcm::session_end_t* end) const;
  // The NMPCM_RELIABILITY event's counters (faults, policy, resets).
  nmpcm_lcm::reliability_t reliability() const;

 private:
  void resend_last();
  template <class Done>
  bool pump_until(Done&& done, std::chrono::milliseconds timeout);
  template <class Done>
  bool await_answer(Done&& done, std::chrono::milliseconds wait);
  void feed(size_t n);
  void on_frame(const protocol::FrameView& f);
  void on_command(const protocol::MotorCommand& m);
  void on_pong(const protocol::Pong& m);
  // Hello -> HelloAck (a fresh nonce each time, derived from the seed); `what`
  // names the step in errors.
  void handshake(const std::string& what);
  // One Ping and its Pong (after tick k; -1: a burst outside the ticks). A disconnect on
  // the way is waited for under --reconnect as one at a tick is (the Pong is then lost).
  void ping_once(uint32_t id, long k);
  void rearm(const std::string& what);
  // TrajectoryBegin and every segment, each acknowledged (resent on a missing ack);
  // a SessionError naming the firmware's reason on a refusal.
  void upload_trajectory(const std::string& what);
  template <class Msg>
  const protocol::TrajectoryAck& await_trajectory_ack(const Msg& m, uint8_t index,
                                                      const std::string& what);
  void check_reset(long k);
  void restart_clock_sync();
  bool reconnect_after(long k, const link::LinkError& e, const char* during = nullptr);
  void close_reset_gap(long first, long end_tick);

  const SessionOptions& opt_;
  SessionLog& log_;
  std::unique_ptr<link::Transport> transport_;
  faults::FaultLayer* fault_layer_ = nullptr;  // owned by transport_, if --fault
  protocol::Decoder decoder_;
  uint8_t tx_buf_[protocol::kMaxFrameBytes];
  uint8_t rx_buf_[4096];
  uint16_t tx_seq_ = 0;
  size_t tx_len_ = 0;
  uint64_t frames_sent_ = 0;
  uint64_t timeouts_ = 0;
  uint64_t unexpected_ = 0;  // valid frames whose payload did not decode
  LockstepCounters lockstep_;
  std::chrono::milliseconds tick_wait_{2000};  // per try of a tick's SensorFrame
  static constexpr std::chrono::milliseconds kPingWait{200};

  // What the dispatcher saw last.
  bool have_hello_ack_ = false;
  protocol::HelloAck hello_ack_{};
  bool have_config_ack_ = false;
  protocol::ConfigAck config_ack_{};
  bool have_command_ = false;
  protocol::MotorCommand command_{};
  bool have_traj_ack_ = false;
  protocol::TrajectoryAck traj_ack_{};
  bool have_traj_ = false;
  sim::TrajectoryUpload traj_;
  std::vector<std::string> firmware_log_;

  // Handshake and arming (sent again after an MCU reset or a reconnect).
  uint32_t hello_nonce_base_ = 0;
  uint32_t hellos_ = 0;       // Hellos sent (the nonce of the next one derives from it)
  protocol::Config cfg_{};    // the arming Config (config_id incremented per send)
  uint64_t held_streak_ = 0;  // lockstep ticks held in a row

  // Clock offset and latency accounting.
  HostClock host_clock_;
  std::unique_ptr<LatencyAccount> account_;
  uint32_t last_pong_id_ = 0;
  double last_rtt_us_ = 0;
  RealtimeLoop* rt_loop_ = nullptr;  // set while the real-time loop runs

  ResetWatch reset_;
  int64_t period_us_ = 0;
  int reconnects_ = 0;  // --reconnect: the link came back after a disconnect
  bool stopped_on_reset_ = false;
  std::string stop_message_;
};

template <class Msg>
void LinkSupervisor::send(const Msg& m) {
  const size_t n = protocol::encode_frame(m, tx_seq_++, tx_buf_, sizeof(tx_buf_));
  if (n == 0) throw SessionError("internal: frame buffer too small for " + std::string(Msg::kName));
  log_.wire(kChWireTx, tx_buf_, n);
  transport_->write(tx_buf_, n);
  tx_len_ = n;
  ++frames_sent_;
}

}  // namespace nmpcm::rig
