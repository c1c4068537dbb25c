// Shared fixtures of the firmware tests: a host-side link to an App (bytes through the
// real codec), a memory Board for the App itself, and frame builders.
#pragma once

#include <cstdint>
#include <cstring>
#include <vector>

#include "nmpcm/app/app.hpp"
#include "nmpcm/boards/host/emulated_mcu.hpp"
#include "nmpcm/protocol/codec.hpp"

namespace nmpcm::test {

// One received frame, payload copied out of the decoder.
struct Frame {
  protocol::MsgType type;
  uint16_t seq;
  std::vector<uint8_t> payload;

  template <class Msg>
  Msg as() const {
    protocol::FrameView v{protocol::kProtocolVersion, type, seq, payload.data(),
                          static_cast<uint16_t>(payload.size())};
    Msg m{};
    if (!protocol::decode_payload(v, &m))
      throw std::runtime_error("frame is not a " + std::string(Msg::kName));
    return m;
  }
};

// Encodes msg into bytes (one frame).
template <class Msg>
std::vector<uint8_t> encode(const Msg& msg, uint16_t seq = 0) {
  std::vector<uint8_t> out(protocol::max_frame_size<Msg>());
  out.resize(protocol::encode_frame(msg, seq, out.data(), out.size()));
  return out;
}

// Decodes a byte stream into frames.
class FrameSink {
 public:
  void feed(const uint8_t* data, size_t n) {
    decoder_.feed(data, n, [this](const protocol::FrameView& f) {
      frames_.push_back(
          Frame{f.type, f.seq, std::vector<uint8_t>(f.payload, f.payload + f.payload_len)});
    });
  }
  // Frames of type Msg received so far (and removes every frame from the sink).
  template <class Msg>
  std::vector<Msg> take() {
    std::vector<Msg> out;
    for (const Frame& f : frames_) {
      if (f.type == Msg::kType) out.push_back(f.as<Msg>());
    }
    frames_.clear();
    return out;
  }
  std::vector<Frame>& frames() { return frames_; }
  const protocol::DecoderStats& stats() const { return decoder_.stats(); }

 private:
  protocol::Decoder decoder_;
  std::vector<Frame> frames_;
};

// The host's side of an EmulatedMcu.
class McuLink {
 public:
  explicit McuLink(boards::host::CycleSource cycles = boards::host::CycleSource::kVirtual)
      : mcu(1, cycles) {}
  template <class Msg>
  void send(const Msg& msg) {
    const std::vector<uint8_t> b = encode(msg, seq_++);
    mcu.receive(b.data(), b.size());
  }
  void send_bytes(const std::vector<uint8_t>& b) { mcu.receive(b.data(), b.size()); }
  // Drains the MCU's transmit queue into the sink; returns the raw bytes too.
  std::vector<uint8_t> drain() {
    std::vector<uint8_t> all;
    uint8_t buf[512];
    size_t n;
    while ((n = mcu.transmit(buf, sizeof(buf))) > 0) all.insert(all.end(), buf, buf + n);
    sink.feed(all.data(), all.size());
    return all;
  }
  template <class Msg>
  std::vector<Msg> take() {
    drain();
    return sink.take<Msg>();
  }

  boards::host::EmulatedMcu mcu;
  FrameSink sink;

 private:
  uint16_t seq_ = 0;
};

// A Board for driving an App directly (counters and estimates are visible there).
class MemoryBoard : public app::Board {
 public:
  size_t read(uint8_t*, size_t) override { return 0; }
  size_t write(const uint8_t* data, size_t n) override {
    tx.insert(tx.end(), data, data + n);
    return n;
  }
  uint64_t now_us() override { return time_us; }
  uint32_t cycles() override { return static_cast<uint32_t>(time_us * 1000u); }
  void set_motors(const float w[4]) override {
    for (int i = 0; i < 4; ++i) motors[i] = w[i];
    ++motor_writes;
    for (int i = 0; i < 4; ++i) {
      if (!(w[i] == w[i])) ++nan_motor_writes;
    }
  }
  app::BoardInfo info() const override {
    app::BoardInfo b{};
    b.cpu_hz = 1000000000u;
    b.boot_counter = 7;
    b.service_bound_us = service_bound_us;
    return b;
  }
  uint64_t time_us = 0;
  uint32_t service_bound_us = 0;  // BoardInfo::service_bound_us reported (read at boot())
  std::vector<uint8_t> tx;
  float motors[4] = {};
  int motor_writes = 0;
  int nan_motor_writes = 0;
};

// A hover SensorFrame at altitude z (truth state), position setpoint overhead.
inline protocol::SensorFrame hover_frame(uint32_t seq, uint64_t sim_time_us, float z = 1.0f) {
  protocol::SensorFrame s{};
  s.sensor_seq = seq;
  s.sim_time_us = sim_time_us;
  s.valid =
      protocol::kValidTruth | protocol::kValidImu | protocol::kValidRange | protocol::kValidFlow;
  s.truth_state[2] = z;
  s.accel_B_mps2[2] = 9.8f;
  s.range_m = z;
  s.ref_mode = static_cast<uint8_t>(protocol::RefMode::kPosition);
  s.ref_pos_W_m[2] = z;
  return s;
}

// A Config that arms the given controller with everything else kept.
inline protocol::Config arm_config(protocol::ControllerKind kind, uint32_t id = 1,
                                   uint8_t arm = 1) {
  protocol::Config c{};
  c.config_id = id;
  c.arm = arm;
  c.controller = static_cast<uint8_t>(kind);
  c.estimator = static_cast<uint8_t>(protocol::Estimator::kTruth);
  return c;
}

}  // namespace nmpcm::test
