// Seeded fault injection on a byte link: a Transport decorator that drops, corrupts,
// duplicates and delays whole frames (0x00-delimited, as the protocol frames them),
// garbles bursts of bytes, and disconnects the link or resets the MCU at a given time,
// in either direction. Same spec + same seed + same traffic = same faults.
// Names, units and the spec grammar are documented in docs/reliability.md.
#pragma once

#include <chrono>
#include <cstdint>
#include <deque>
#include <memory>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "nmpcm/link/transport.hpp"

namespace nmpcm::faults {

// Direction of a fault: uplink = rig -> MCU (write), downlink = MCU -> rig (read).
enum class Direction : uint8_t { kUp = 0, kDown = 1 };
inline constexpr int kDirections = 2;
const char* direction_name(Direction d);

// The faults of one direction.
struct DirectionFaults {
  double drop = 0.0;             // [-] probability a frame is lost
  double corrupt = 0.0;          // [-] probability one bit of a frame is flipped
  double dup = 0.0;              // [-] probability a frame is delivered twice
  double delay_mean_us = 0.0;    // [us] extra delay of every frame (order is kept)
  double delay_jitter_us = 0.0;  // [us] uniform jitter: delay in mean +- jitter, >= 0
  uint32_t burst_len = 0;        // [B] length of a garbled burst (random bytes)
  double burst_p = 0.0;          // [-] probability per byte that a burst starts there
  bool any() const {
    return drop > 0 || corrupt > 0 || dup > 0 || delay_mean_us > 0 || delay_jitter_us > 0 ||
           (burst_len > 0 && burst_p > 0);
  }
};

// A parsed --fault spec.
struct FaultSpec {
  DirectionFaults dir[kDirections];  // indexed by Direction
  double disconnect_at_s = -1.0;     // [s, link time] link drops at this time (< 0: never)
  double mcu_reset_at_s = -1.0;      // [s, link time] MCU reset at this time (< 0: never)
  uint64_t seed = 1;                 // RNG seed (the rig passes its --seed unless given)
  bool seed_given = false;           // "seed:N" was in the spec
  std::string text;                  // the spec as given
  const DirectionFaults& up() const { return dir[0]; }
  const DirectionFaults& down() const { return dir[1]; }
  bool empty() const {
    return !dir[0].any() && !dir[1].any() && disconnect_at_s < 0 && mcu_reset_at_s < 0;
  }
};

// A spec that does not parse; what() names the offending token.
class FaultSpecError : public std::invalid_argument {
 public:
  explicit FaultSpecError(const std::string& m) : std::invalid_argument(m) {}
};

// Parses "drop:0.01,corrupt:0.001,dup:0.001,delay:2000±500,burst:8@0.001,
// disconnect-at:5.0,mcu-reset-at:3.0,seed:7". A frame fault without prefix applies to
// both directions; "up." / "down." restricts it ("down.drop:0.05"). "" = no faults.
// Throws FaultSpecError.
FaultSpec parse_fault_spec(const std::string& text);

// The names parse_fault_spec accepts, for --help texts.
std::string fault_spec_help();

// What was injected, per direction, and the link events.
struct FaultCounters {
  uint64_t frames[kDirections] = {};       // [-] frames that passed the layer (before faults)
  uint64_t dropped[kDirections] = {};      // [-] frames removed
  uint64_t corrupted[kDirections] = {};    // [-] frames with one bit flipped
  uint64_t duplicated[kDirections] = {};   // [-] frames delivered a second time
  uint64_t delayed[kDirections] = {};      // [-] frames held back (> 0 us)
  uint64_t bursts[kDirections] = {};       // [-] garbled bursts started
  uint64_t burst_bytes[kDirections] = {};  // [B] bytes replaced by bursts
  uint64_t frames_hit_by_burst[kDirections] = {};  // [-] frames containing a burst byte
  uint32_t disconnects = 0;                        // [-] injected disconnects
  uint32_t mcu_resets = 0;                         // [-] injected MCU resets carried out
  uint32_t mcu_resets_unsupported = 0;             // [-] resets the link could not do
  // Frames altered in their bytes (corrupt or burst): none of these may be accepted.
  uint64_t altered(Direction d) const {
    const int i = static_cast<int>(d);
    return corrupted[i] + frames_hit_by_burst[i];
  }
};

// One injected fault, for the recorder and the tests.
struct FaultEvent {
  enum class Kind : uint8_t { kDrop, kCorrupt, kDup, kBurst, kDisconnect, kMcuReset };
  Kind kind;
  Direction direction;   // (kDisconnect / kMcuReset: kUp)
  uint64_t frame_index;  // [-] index of the frame in its direction (0-based)
  double link_time_s;    // [s] link time of the injection
};
const char* fault_kind_name(FaultEvent::Kind k);

// The decorator. Owns the inner transport. Frame faults act on complete frames: bytes
// after the last 0x00 wait in the layer until their delimiter arrives.
// Link time: the MCU time the rig sets with set_mcu_time_us() when the inner link has a
// virtual clock (lockstep over "emulated") or the rig asked for it with
// use_rig_time(true) (lockstep over any link: the simulation time), otherwise
// wall-clock time since the layer was created. Delays always use the wall clock.
class FaultLayer : public link::Transport {
 public:
  FaultLayer(std::unique_ptr<link::Transport> inner, const FaultSpec& spec);
  ~FaultLayer() override;

  void write(const uint8_t* data, size_t n) override;
  size_t read(uint8_t* out, size_t cap, std::chrono::microseconds timeout) override;
  std::string describe() const override;
  // After an injected disconnect: the link comes back (a re-plugged cable) and the
  // layer forgets its half-received bytes. Otherwise forwarded to the inner link.
  bool reconnect(std::chrono::milliseconds timeout) override;
  void set_mcu_time_us(uint64_t t_us) override;
  bool has_virtual_clock() const override;
  bool reset_mcu() override;

  const FaultCounters& counters() const { return counters_; }
  const std::vector<FaultEvent>& events() const { return events_; }
  const FaultSpec& spec() const { return spec_; }
  link::Transport& inner() { return *inner_; }
  // [s] link time now.
  double link_time_s() const;
  // Link time = the time set with set_mcu_time_us() whatever the inner link (lockstep
  // sessions: disconnect-at / mcu-reset-at in simulated seconds on pty and qemu too).
  void use_rig_time(bool on) { rig_time_ = on; }
  // Writes held back by an uplink delay are sent now if due (read() and write() call it).
  void pump();

 private:
  struct Pending {
    std::vector<uint8_t> bytes;
    std::chrono::steady_clock::time_point due;
  };
  struct Lane {
    std::mt19937_64 rng;
    std::vector<uint8_t> partial;  // bytes of the frame being assembled
    bool partial_hit_by_burst = false;
    uint32_t burst_left = 0;
    std::deque<Pending> queue;  // frames waiting for their due time
    std::chrono::steady_clock::time_point last_due{};
  };
  void check_link_events();
  void ingest(Direction d, const uint8_t* data, size_t n);
  void frame_done(Direction d);
  double uniform(Lane& lane);
  Lane& lane(Direction d) { return lanes_[static_cast<int>(d)]; }
  void record(FaultEvent::Kind k, Direction d, uint64_t frame);

  std::unique_ptr<link::Transport> inner_;
  FaultSpec spec_;
  Lane lanes_[kDirections];
  FaultCounters counters_;
  std::vector<FaultEvent> events_;
  std::chrono::steady_clock::time_point start_;
  uint64_t mcu_time_us_ = 0;
  bool mcu_time_set_ = false;
  bool rig_time_ = false;
  bool disconnected_ = false;
  bool disconnect_done_ = false;
  bool reset_done_ = false;
  std::vector<uint8_t> ready_down_;  // downlink bytes due, not yet returned by read()
};

// Wraps `inner` in a FaultLayer when spec is not empty (else returns inner). The rig's
// --seed is used unless the spec has its own "seed:N".
std::unique_ptr<link::Transport> with_faults(std::unique_ptr<link::Transport> inner,
                                             const std::string& spec, uint64_t rig_seed);

}  // namespace nmpcm::faults
