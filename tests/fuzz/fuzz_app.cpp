// libFuzzer target on the firmware App's byte input path: a real nmpcm::app::App over
// a fuzzing Board whose read() hands over the input as received UART/USB bytes, in
// chunks, with the MCU clock advancing. Input format: app_input.hpp (raw bytes, or
// records framed by the protocol's own encoder so they pass the CRC).
//
// Built by clang++ with -fsanitize=fuzzer,address,undefined -fno-sanitize-recover, so a
// memory error or UB is a crash; the invariants below are checked after every frame the
// App handles and every clock step, and a violation aborts (a crash for libFuzzer):
//   - every set_motors() value is finite and in [0, the mixer's rotor maximum];
//   - not armed (disarmed or failsafe) => the motors hold the safe command (0);
//   - a SensorFrame with NaN/Inf in a field the App uses never moves a motor: afterwards
//     the motors are 0, and if the App was armed the failsafe is latched;
//   - armed => a SensorFrame or the arming came less than the sensor timeout ago (MCU
//     time); a latched failsafe stays latched until an accepted re-arm, which needs an
//     accepted disarm after the latch;
//   - a refused Config never has a non-finite value accepted; the configuration in force
//     always lies within the documented limits;
//   - each SensorFrame is answered by exactly one MotorCommand (same sensor_seq, finite,
//     equal to what the motors got), each Config by one ConfigAck (same id), Hello by
//     HelloAck (nonce echoed), Ping by Pong; everything the App sends decodes cleanly;
//   - the App's frame/CRC counters equal those of a second decoder fed the same bytes.
// The same file, built by g++ without libFuzzer, is the regression test of the committed
// corpus (test_fuzz_app_corpus.cpp).
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <new>

#include "app_input.hpp"
#include "nmpcm/app/app.hpp"
#include "nmpcm/core/mixer.hpp"
#include "nmpcm/protocol/codec.hpp"

namespace {

using namespace nmpcm;
using protocol::FailsafeReason;

[[noreturn]] void fail(const char* what, long a = 0, long b = 0) {
  std::fprintf(stderr, "fuzz_app: invariant violated: %s (%ld, %ld)\n", what, a, b);
  std::fflush(stderr);
  std::abort();
}
#define FUZZ_CHECK(cond)                \
  do {                                  \
    if (!(cond)) fail(#cond, __LINE__); \
  } while (0)

constexpr float kRotorMax = static_cast<float>(core::Mixer<float>::kDefaultRotorMaxRadps);
constexpr size_t kRxCapacity = 16384;
constexpr int kMaxSensorFrames = 24;  // per input: bounds the NMPC solves per execution
constexpr int kMaxRecords = 256;

// NMPCM_FUZZ_TRACE=1: one line per step on stderr (to read a reproducer).
const bool kTrace = std::getenv("NMPCM_FUZZ_TRACE") != nullptr;

bool finite(float v) {
  return std::isfinite(v);
}
bool all_finite(const float* v, int n) {
  for (int i = 0; i < n; ++i)
    if (!finite(v[i])) return false;
  return true;
}

// The frame a decoder accepted, copied out of its buffer.
struct Frame {
  bool present = false;
  protocol::MsgType type{};
  uint16_t len = 0;
  uint8_t payload[protocol::kMaxPayloadBytes]{};
  void set(const protocol::FrameView& f) {
    present = true;
    type = f.type;
    len = f.payload_len;
    std::memcpy(payload, f.payload, f.payload_len);
  }
  template <class Msg>
  bool as(Msg* m) const {
    if (!present || type != Msg::kType || len != protocol::payload_size<Msg>()) return false;
    protocol::detail::decode_fields(payload, m);
    return true;
  }
};

// What the App sent during one step.
struct Responses {
  int motor = 0, config_ack = 0, hello_ack = 0, pong = 0, status = 0, other = 0;
  protocol::MotorCommand last_motor{};
  protocol::ConfigAck last_ack{};
  protocol::HelloAck last_hello{};
  protocol::Pong last_pong{};
};

class FuzzBoard final : public app::Board {
 public:
  // Setup from the input header.
  void setup(uint8_t setup_byte, uint8_t chunk) {
    cpu_hz_ = fuzz::kCpuHz[(setup_byte >> 1) & 3u];
    cycle_step_ = fuzz::kCycleStep[(setup_byte >> 3) & 3u];
    tx_refuses_ = (setup_byte & (1u << 5)) != 0;
    set_chunk(chunk);
  }
  void set_chunk(uint8_t c) { chunk_ = static_cast<size_t>(c % 64u) + 1u; }

  // Received bytes waiting for the App.
  void push(const uint8_t* p, size_t n) {
    if (rx_tail_ + n > kRxCapacity) {  // compact (the App has read everything before head)
      std::memmove(rx_, rx_ + rx_head_, rx_tail_ - rx_head_);
      rx_tail_ -= rx_head_;
      rx_head_ = 0;
    }
    if (rx_tail_ + n > kRxCapacity) n = kRxCapacity - rx_tail_;
    std::memcpy(rx_ + rx_tail_, p, n);
    rx_tail_ += n;
  }
  size_t pending() const { return rx_tail_ - rx_head_; }
  // Lets read() hand over bytes up to and including the next delimiter: at most one
  // frame completes per App::poll(), so the invariants are checked after each frame.
  void open_gate() { gate_ = true; }
  // MCU reset: the App's decoder starts from zero, so does the shadow; so do the writes.
  void reboot() {
    shadow_.reset();
    writes = 0;
  }

  size_t read(uint8_t* out, size_t capacity) override {
    if (!gate_) return 0;
    size_t n = pending();
    if (n > capacity) n = capacity;
    if (n > chunk_) n = chunk_;
    // memchr, not a byte loop: the loop's per-byte comparisons were traced by libFuzzer
    // (harness work, no coverage of the App); same result.
    if (const void* z = std::memchr(rx_ + rx_head_, 0x00, n)) {
      n = static_cast<size_t>(static_cast<const uint8_t*>(z) - (rx_ + rx_head_)) + 1u;
      gate_ = false;
    }
    std::memcpy(out, rx_ + rx_head_, n);
    shadow_.feed(rx_ + rx_head_, n, [this](const protocol::FrameView& f) {
      if (rx_frame.present) fail("two frames completed in one poll");
      rx_frame.set(f);
    });
    rx_head_ += n;
    return n;
  }

  size_t write(const uint8_t* data, size_t n) override {
    ++writes;
    if (tx_refuses_) return 0;
    tx_.feed(data, n, [this](const protocol::FrameView& f) { on_tx(f); });
    return n;
  }
  uint64_t now_us() override { return now; }
  uint32_t cycles() override {
    cycles_ += cycle_step_;
    return cycles_;
  }
  void set_motors(const float rotor_radps[4]) override {
    for (int i = 0; i < 4; ++i) {
      const float w = rotor_radps[i];
      if (!finite(w)) fail("set_motors: non-finite rotor speed", i);
      if (w < 0.0f || w > kRotorMax) fail("set_motors: rotor speed out of range", i);
      motors[i] = w;
    }
  }
  app::BoardInfo info() const override {
    app::BoardInfo b{};
    b.board = protocol::Board::kHost;
    b.cpu_hz = cpu_hz_;
    b.boot_counter = boot_counter;
    return b;
  }

  void on_tx(const protocol::FrameView& f) {
    switch (f.type) {
      case protocol::MsgType::kMotorCommand:
        ++resp.motor;
        FUZZ_CHECK(protocol::decode_payload(f, &resp.last_motor));
        break;
      case protocol::MsgType::kConfigAck:
        ++resp.config_ack;
        FUZZ_CHECK(protocol::decode_payload(f, &resp.last_ack));
        break;
      case protocol::MsgType::kHelloAck:
        ++resp.hello_ack;
        FUZZ_CHECK(protocol::decode_payload(f, &resp.last_hello));
        break;
      case protocol::MsgType::kPong:
        ++resp.pong;
        FUZZ_CHECK(protocol::decode_payload(f, &resp.last_pong));
        break;
      case protocol::MsgType::kStatus: {
        ++resp.status;
        protocol::Status st{};
        FUZZ_CHECK(protocol::decode_payload(f, &st));
        // The failsafe's MCU times: none before a latch, the latch after the frame it
        // follows, both in the past.
        if (st.failsafe == 0) FUZZ_CHECK(st.failsafe_us == 0);
        if (st.failsafe != 0) FUZZ_CHECK(st.failsafe_us >= st.last_sensor_us);
        FUZZ_CHECK(st.failsafe_us <= st.uptime_us && st.last_sensor_us <= st.uptime_us);
        break;
      }
      default:
        ++resp.other;
        break;
    }
  }

  bool tx_refuses() const { return tx_refuses_; }
  const protocol::Decoder& tx_decoder() const { return tx_; }
  const protocol::Decoder& shadow() const { return shadow_; }

  uint64_t now = 0;
  uint32_t boot_counter = 1;
  uint32_t writes = 0;
  float motors[4] = {0, 0, 0, 0};
  Frame rx_frame;  // the frame the App's decoder completed in this step (shadow copy)
  Responses resp;

 private:
  uint8_t rx_[kRxCapacity]{};
  size_t rx_head_ = 0, rx_tail_ = 0;
  size_t chunk_ = 64;
  bool gate_ = false;
  uint32_t cpu_hz_ = 1000000000u;
  uint32_t cycle_step_ = 1000;
  uint32_t cycles_ = 0;
  bool tx_refuses_ = false;
  protocol::Decoder shadow_;  // fed the same bytes as the App: its counters must agree
  protocol::Decoder tx_;      // the App's output
};

// Field k (0..kSensorFloats-1) of a SensorFrame.
float* sensor_field(protocol::SensorFrame& m, int k) {
  if (k < 3) return &m.accel_B_mps2[k];
  if (k < 6) return &m.gyro_B_radps[k - 3];
  if (k < 8) return &m.flow_B_radps[k - 6];
  if (k < 9) return &m.range_m;
  if (k < 21) return &m.truth_state[k - 9];
  if (k < 24) return &m.ref_pos_W_m[k - 21];
  if (k < 25) return &m.ref_yaw_rad;
  return &m.ref_att_rad[k - 25];
}

// The fields the App uses (the groups marked valid, the references) are all finite:
// the harness's own statement of the rule, not the App's code.
bool sensor_used_finite(const protocol::SensorFrame& m) {
  bool ok = all_finite(m.ref_pos_W_m, 3) && finite(m.ref_yaw_rad) && all_finite(m.ref_att_rad, 2);
  if (m.valid & protocol::kValidImu)
    ok = ok && all_finite(m.accel_B_mps2, 3) && all_finite(m.gyro_B_radps, 3);
  if (m.valid & protocol::kValidFlow) ok = ok && all_finite(m.flow_B_radps, 2);
  if (m.valid & protocol::kValidRange) ok = ok && finite(m.range_m);
  if (m.valid & protocol::kValidTruth) ok = ok && all_finite(m.truth_state, 12);
  return ok;
}

// Sequential reader over the input; 0 once exhausted.
class Reader {
 public:
  Reader(const uint8_t* d, size_t n) : d_(d), n_(n) {}
  bool empty() const { return i_ >= n_; }
  uint8_t u8() { return i_ < n_ ? d_[i_++] : 0; }
  uint16_t u16() { return static_cast<uint16_t>(u8() | (u8() << 8)); }
  uint32_t u32() { return static_cast<uint32_t>(u16()) | (static_cast<uint32_t>(u16()) << 16); }
  float f32() {
    const uint32_t b = u32();
    float f;
    std::memcpy(&f, &b, sizeof(f));
    return f;
  }
  // Copies up to n bytes; returns how many.
  size_t take(uint8_t* out, size_t n) {
    size_t k = 0;
    while (k < n && i_ < n_) out[k++] = d_[i_++];
    for (size_t j = k; j < n; ++j) out[j] = 0;
    return k;
  }
  float hostile() {
    const uint8_t s = static_cast<uint8_t>(u8() % fuzz::kHostileCount);
    constexpr float kInf = std::numeric_limits<float>::infinity();
    switch (s) {
      case 0:
        return std::numeric_limits<float>::quiet_NaN();
      case 1: {
        const uint32_t bits = 0xFFA00001u;  // negative signalling-pattern NaN
        float f;
        std::memcpy(&f, &bits, sizeof(f));
        return f;
      }
      case 2:
        return kInf;
      case 3:
        return -kInf;
      case 4:
        return std::numeric_limits<float>::max();
      case 5:
        return -std::numeric_limits<float>::max();
      case 6:
        return 1e20f;
      case 7:
        return -1e20f;
      case 8:
        return std::numeric_limits<float>::denorm_min();
      case 9:
        return 0.0f;
      case 10:
        return -0.0f;
      case 11:
        return 1e6f;
      case 12:
        return -1e6f;
      case 13:
        return static_cast<float>(static_cast<int8_t>(u8())) * 0.25f;
      case 14:
        return static_cast<float>(static_cast<int8_t>(u8())) * (1.0f / 64.0f);
      default:
        return f32();
    }
  }

 private:
  const uint8_t* d_;
  size_t n_;
  size_t i_ = 0;
};

class Harness {
 public:
  Harness() = default;

  int run(const uint8_t* data, size_t size) {
    Reader r(data, size);
    const uint8_t setup = r.u8();
    const uint8_t chunk = r.u8();
    board_.setup(setup, chunk);
    const uint8_t tstep = r.u8();
    board_.now = 1000;
    boot();
    if ((setup & 1u) == 0) {
      raw_mode(r, static_cast<size_t>(chunk % 64u) + 1u, tstep);
    } else {
      framed_mode(r);
    }
    // The end of the session: the frames stop; one poll past the timeout must find the
    // failsafe latched.
    board_.now += static_cast<uint64_t>(app_->config().sensor_timeout_ms) * 1000u;
    deliver();
    FUZZ_CHECK(!app_->armed());
    return 0;
  }

 private:
  void boot() {
    board_.reboot();
    app_->boot();
    last_sensor_us_ = 0;
    armed_at_us_ = 0;
    need_disarm_ = false;
    was_armed_ = false;
    check_state();
  }

  // The stream arrives chunk bytes at a time, the clock advancing tstep * 100 us before each.
  void raw_mode(Reader& r, size_t chunk_bytes, uint8_t tstep) {
    uint8_t chunk[64];
    while (!r.empty()) {
      board_.now += static_cast<uint64_t>(tstep) * 100u;
      const size_t n = r.take(chunk, chunk_bytes);
      board_.push(chunk, n);
      deliver();
    }
  }

  void framed_mode(Reader& r) {
    int sensors = 0;
    for (int rec = 0; rec < kMaxRecords && !r.empty(); ++rec) {
      const uint8_t op = static_cast<uint8_t>(r.u8() % fuzz::kOpCount);
      switch (op) {
        case fuzz::kOpHello: {
          const uint8_t fl = r.u8();
          protocol::Hello h{};
          h.protocol_version = (fl & 1u) ? static_cast<uint8_t>(protocol::kProtocolVersion + 1)
                                         : protocol::kProtocolVersion;
          h.schema_hash = (fl & 2u) ? ~protocol::kSchemaHash : protocol::kSchemaHash;
          h.host_nonce = r.u32();
          send(h);
          break;
        }
        case fuzz::kOpConfig:
          send(make_config(r));
          break;
        case fuzz::kOpSensor: {
          if (++sensors > kMaxSensorFrames) return;
          uint32_t mcu_dt = 0;
          const protocol::SensorFrame m = make_sensor(r, &mcu_dt);
          board_.now += mcu_dt;
          send(m);
          break;
        }
        case fuzz::kOpSensorRaw: {
          if (++sensors > kMaxSensorFrames) return;
          uint8_t p[protocol::payload_size<protocol::SensorFrame>()];
          r.take(p, sizeof(p));
          protocol::SensorFrame m{};
          protocol::detail::decode_fields(p, &m);
          board_.now += 20000;
          send(m);
          break;
        }
        case fuzz::kOpPing: {
          protocol::Ping p{};
          p.ping_id = r.u32();
          p.host_tx_us = r.u32();
          send(p);
          break;
        }
        case fuzz::kOpAnyRaw: {
          const auto want = static_cast<protocol::MsgType>(r.u8() % 10u + 1u);
          if (want == protocol::MsgType::kSensorFrame && ++sensors > kMaxSensorFrames) return;
          uint8_t p[protocol::kMaxPayloadBytes];
          r.take(p, protocol::payload_size(want));
          protocol::for_each_message_type([&](auto msg) {
            if (decltype(msg)::kType != want) return;
            protocol::detail::decode_fields(p, &msg);
            send(msg);
          });
          break;
        }
        case fuzz::kOpGarbage: {
          uint8_t g[64];
          const size_t n = r.take(g, static_cast<size_t>(r.u8() % 64u) + 1u);
          board_.push(g, n);
          deliver();
          break;
        }
        case fuzz::kOpCorruptNext:
          corrupt_pos_ = r.u8();
          corrupt_how_ = static_cast<uint8_t>(r.u8() % 8u);
          corrupt_ = true;
          break;
        case fuzz::kOpTime: {
          const uint8_t sel = static_cast<uint8_t>(r.u8() % fuzz::kTimeSelCount);
          uint64_t dt = sel < 8 ? fuzz::kTimeStepUs[sel]
                                : (sel == 8 ? static_cast<uint64_t>(r.u16()) * 1000u : r.u32());
          advance(dt);
          break;
        }
        case fuzz::kOpSeq:
          seq_ = r.u16();
          break;
        case fuzz::kOpReboot:
          ++board_.boot_counter;
          boot();
          break;
        case fuzz::kOpDup:
          if (last_len_ > 0) {
            board_.push(last_frame_, last_len_);
            deliver();
          }
          break;
        case fuzz::kOpChunk:
          board_.set_chunk(r.u8());
          break;
        default:
          break;
      }
    }
  }

  protocol::Config make_config(Reader& r) {
    protocol::Config c{};
    const uint8_t fl = r.u8();
    const uint8_t ctl = r.u8();
    c.controller = ctl < 250 ? static_cast<uint8_t>(ctl % 4u) : ctl;
    c.horizon = static_cast<uint8_t>(r.u8() % 24u);
    const uint8_t to = static_cast<uint8_t>(r.u8() % fuzz::kTimeoutSelCount);
    c.sensor_timeout_ms = to < fuzz::kTimeoutSelCount - 1 ? fuzz::kTimeoutMs[to] : r.u16();
    const uint8_t ts = static_cast<uint8_t>(r.u8() % fuzz::kTsSelCount);
    c.ts_s = ts < fuzz::kTsSelCount - 1 ? fuzz::kTsS[ts] : r.hostile();
    const uint8_t ms = static_cast<uint8_t>(r.u8() % fuzz::kMassSelCount);
    c.mass_kg = ms < fuzz::kMassSelCount - 1 ? fuzz::kMassKg[ms] : r.hostile();
    c.arm = (fl & fuzz::kCfgArm) ? 1 : 0;
    c.weights_valid = (fl & fuzz::kCfgWeights) ? 1 : 0;
    c.estimator = (fl & fuzz::kCfgEkf) ? 1 : 0;
    if (fl & fuzz::kCfgRawArm) c.arm = r.u8();
    if (fl & fuzz::kCfgRawWeightsValid) c.weights_valid = r.u8();
    if (fl & fuzz::kCfgRawEstimator) c.estimator = r.u8();
    if (c.weights_valid == 1) {
      const uint8_t base = static_cast<uint8_t>(r.u8() % fuzz::kWeightBaseCount);
      const float w = base == 0 ? 1.0f : (base == 1 ? 0.0f : app::kMaxWeight);
      for (float& x : c.stage_weights) x = w;
      const int k = r.u8() % 4;
      for (int i = 0; i < k; ++i) {
        const int idx = r.u8() % 16;
        c.stage_weights[idx] = r.hostile();
      }
    }
    if (fl & fuzz::kCfgDelays) {
      c.sensor_delays_valid = 1;
      for (float* d : {&c.flow_delay_s, &c.range_delay_s}) {
        const uint8_t sel = static_cast<uint8_t>(r.u8() % fuzz::kDelaySelCount);
        *d = sel < fuzz::kDelaySelCount - 1 ? fuzz::kDelayS[sel] : r.hostile();
      }
    }
    c.config_id = config_id_++;
    return c;
  }

  protocol::SensorFrame make_sensor(Reader& r, uint32_t* mcu_dt) {
    protocol::SensorFrame m{};
    const uint8_t fl = r.u8();
    const uint8_t vs = r.u8();
    m.valid = vs < 192 ? fuzz::kValidPresets[vs % 4u] : static_cast<uint8_t>(vs - 192u);
    m.ref_mode = (fl & 1u) ? static_cast<uint8_t>(protocol::RefMode::kAttitude)
                           : static_cast<uint8_t>(protocol::RefMode::kPosition);
    // Nominal hover at 1 m: truth, an IMU at rest, range 1 m, no flow.
    m.truth_state[2] = 1.0f;
    m.accel_B_mps2[2] = 9.81f;
    m.range_m = 1.0f;
    m.ref_pos_W_m[2] = 1.0f;
    const int k = r.u8() % 5;
    for (int i = 0; i < k; ++i) {
      const int field = r.u8() % fuzz::kSensorFloats;
      *sensor_field(m, field) = r.hostile();
    }
    m.sensor_seq = (fl & 2u) ? r.u32() : sensor_seq_;
    ++sensor_seq_;
    const int dsel = (fl >> 2) & 7;
    const int64_t dt = dsel == 7 ? static_cast<int64_t>(r.u32()) : fuzz::kSimDtUs[dsel];
    sim_us_ = static_cast<uint64_t>(static_cast<int64_t>(sim_us_) + dt);  // may wrap: hostile
    m.sim_time_us = sim_us_;
    *mcu_dt = fuzz::kMcuDtUs[(fl >> 5) & 7];
    return m;
  }

  template <class Msg>
  void send(const Msg& msg) {
    uint8_t buf[protocol::kMaxFrameBytes];
    size_t n = protocol::encode_frame(msg, seq_++, buf, sizeof(buf));
    FUZZ_CHECK(n > 0);
    std::memcpy(last_frame_, buf, n);
    last_len_ = n;
    if (corrupt_) {
      corrupt_ = false;
      if (corrupt_how_ == 7) {
        n = corrupt_pos_ % n;  // cut: the next frame runs into this one
      } else {
        buf[corrupt_pos_ % (n - 1)] ^= static_cast<uint8_t>(1u << corrupt_how_);
      }
    }
    board_.push(buf, n);
    deliver();
  }

  // Advances the MCU clock by dt in polls 10 ms apart (as a main loop would; the first 32,
  // then the rest at once), checking after each.
  void advance(uint64_t dt) {
    const uint64_t end = board_.now + dt;
    int steps = 0;
    while (board_.now < end) {
      const uint64_t step = (end - board_.now > 10000u && steps < 32) ? 10000u : end - board_.now;
      board_.now += step;
      ++steps;
      deliver();
    }
  }

  // Polls the App until every pending byte is consumed (at least once), checking the
  // invariants after each poll.
  void deliver() {
    do {
      const bool armed_before = app_->armed();
      const FailsafeReason fs_before = app_->failsafe();
      const uint32_t ticks_before = app_->counters().control_ticks;
      board_.rx_frame.present = false;
      board_.resp = Responses{};
      board_.open_gate();
      app_->poll();
      check_step(armed_before, fs_before, ticks_before);
    } while (board_.pending() > 0);
  }

  void check_step(bool armed_before, FailsafeReason fs_before, uint32_t ticks_before) {
    const Frame& f = board_.rx_frame;
    const Responses& rs = board_.resp;
    const bool tx = !board_.tx_refuses();
    const uint64_t now = board_.now;
    bool accepted_arm = false;
    if (kTrace) {
      std::fprintf(stderr, "t=%llu frame=%d armed %d->%d failsafe %d->%d motors %g %g %g %g\n",
                   static_cast<unsigned long long>(now), f.present ? static_cast<int>(f.type) : 0,
                   armed_before, app_->armed(), static_cast<int>(fs_before),
                   static_cast<int>(app_->failsafe()), static_cast<double>(board_.motors[0]),
                   static_cast<double>(board_.motors[1]), static_cast<double>(board_.motors[2]),
                   static_cast<double>(board_.motors[3]));
      const float* x = app_->state_estimate();
      std::fprintf(stderr, "  x_est");
      for (int i = 0; i < 12; ++i) std::fprintf(stderr, " %g", static_cast<double>(x[i]));
      std::fprintf(stderr, "\n");
    }

    protocol::SensorFrame sf{};
    protocol::Config cf{};
    protocol::Hello hello{};
    protocol::Ping ping{};
    if (f.as(&sf)) {
      last_sensor_us_ = now;
      FUZZ_CHECK(app_->counters().control_ticks == ticks_before + 1);
      if (tx) {
        FUZZ_CHECK(rs.motor == 1);
        const protocol::MotorCommand& mc = rs.last_motor;
        FUZZ_CHECK(mc.sensor_seq == sf.sensor_seq);
        FUZZ_CHECK(all_finite(mc.rotor_radps, 4) && all_finite(mc.u, 4));
        for (int i = 0; i < 4; ++i) FUZZ_CHECK(mc.rotor_radps[i] == board_.motors[i]);
        FUZZ_CHECK(((mc.flags & protocol::kFlagArmed) != 0) == app_->armed());
      }
      if (!sensor_used_finite(sf)) {
        // The rule of the issue: a NaN/Inf input never reaches a motor.
        FUZZ_CHECK(!app_->armed());
        for (float w : board_.motors) FUZZ_CHECK(w == 0.0f);
        if (armed_before) FUZZ_CHECK(app_->failsafe() != FailsafeReason::kNone);
      }
    } else if (f.as(&cf)) {
      const bool nonfinite =
          !finite(cf.ts_s) || !finite(cf.mass_kg) ||
          (cf.weights_valid == 1 && !all_finite(cf.stage_weights, 16)) ||
          (cf.sensor_delays_valid == 1 && (!finite(cf.flow_delay_s) || !finite(cf.range_delay_s)));
      const bool newly_armed = !armed_before && app_->armed();
      // Only an accepted Config with arm = 1 arms; never one with a non-finite value, nor
      // a re-arm after a failsafe without an accepted disarm in between.
      if (newly_armed) {
        FUZZ_CHECK(cf.arm == 1 && !nonfinite && !need_disarm_);
        accepted_arm = true;
      }
      if (tx) {
        FUZZ_CHECK(rs.config_ack == 1);
        FUZZ_CHECK(rs.last_ack.config_id == cf.config_id);
        const bool ok = rs.last_ack.accepted == 1;
        FUZZ_CHECK(ok == (rs.last_ack.reason == 0));
        if (nonfinite) FUZZ_CHECK(!ok);
        if (cf.arm == 1 && need_disarm_) FUZZ_CHECK(!ok);
        if (ok && cf.arm == 0) {
          need_disarm_ = false;
          FUZZ_CHECK(!app_->armed());
        }
        if (ok && cf.arm == 1 && !armed_before) FUZZ_CHECK(newly_armed);
        if (!ok) FUZZ_CHECK(!newly_armed);
      } else if (cf.arm == 0) {
        need_disarm_ = false;  // no ConfigAck to tell whether the disarm was accepted
      }
    } else if (f.as(&hello)) {
      if (tx) {
        FUZZ_CHECK(rs.hello_ack == 1);
        FUZZ_CHECK(rs.last_hello.host_nonce == hello.host_nonce);
        FUZZ_CHECK(rs.last_hello.schema_hash == protocol::kSchemaHash);
        FUZZ_CHECK(rs.last_hello.boot_counter == board_.boot_counter);
      }
    } else if (f.as(&ping)) {
      if (tx) {
        FUZZ_CHECK(rs.pong == 1);
        FUZZ_CHECK(rs.last_pong.ping_id == ping.ping_id && rs.last_pong.mcu_rx_us == now);
      }
    } else {
      FUZZ_CHECK(rs.motor == 0 && rs.config_ack == 0 && rs.hello_ack == 0 && rs.pong == 0);
      FUZZ_CHECK(app_->counters().control_ticks == ticks_before);
    }
    if (!tx) FUZZ_CHECK(rs.motor + rs.config_ack + rs.hello_ack + rs.pong + rs.status == 0);
    FUZZ_CHECK(rs.other == 0);

    // Failsafe latch: never cleared but by an accepted arming; a new latch needs a disarm.
    const FailsafeReason fs = app_->failsafe();
    if (fs_before != FailsafeReason::kNone && !accepted_arm) FUZZ_CHECK(fs == fs_before);
    if (fs != FailsafeReason::kNone && fs_before == FailsafeReason::kNone) {
      FUZZ_CHECK(armed_before);  // only an armed App latches
      need_disarm_ = true;
    }
    if (accepted_arm && !armed_before) FUZZ_CHECK(fs == FailsafeReason::kNone);
    if (app_->armed() && !was_armed_) armed_at_us_ = now;
    was_armed_ = app_->armed();
    // Sensor timeout, in MCU time: armed only while a frame or the arming is recent enough.
    if (app_->armed()) {
      const uint64_t since = last_sensor_us_ > armed_at_us_ ? last_sensor_us_ : armed_at_us_;
      const uint64_t timeout_us = static_cast<uint64_t>(app_->config().sensor_timeout_ms) * 1000u;
      if (now - since >= timeout_us)
        fail("armed past the sensor timeout", static_cast<long>(now - since));
    }
    check_state();
  }

  void check_state() {
    const float* rot = app_->last_rotor_radps();
    for (int i = 0; i < 4; ++i) FUZZ_CHECK(rot[i] == board_.motors[i]);
    if (!app_->armed()) {
      for (float w : board_.motors) FUZZ_CHECK(w == 0.0f);
    }
    FUZZ_CHECK(all_finite(app_->state_estimate(), 12));
    const app::AppConfig& c = app_->config();
    FUZZ_CHECK(c.horizon >= 1 && c.horizon <= app::kMaxHorizon);
    FUZZ_CHECK(c.ts_s >= app::kMinTsS && c.ts_s <= app::kMaxTsS);
    FUZZ_CHECK(c.sensor_timeout_ms >= 1 && c.sensor_timeout_ms <= app::kMaxSensorTimeoutMs);
    FUZZ_CHECK(static_cast<float>(c.sensor_timeout_ms) >= 2000.0f * c.ts_s);
    FUZZ_CHECK(c.mass_kg >= 0.5f && c.mass_kg <= 5.0f);
    FUZZ_CHECK(static_cast<uint8_t>(c.controller) <=
               static_cast<uint8_t>(protocol::ControllerKind::kHold));
    if (c.weights_valid) {
      for (float w : c.stage_weights) FUZZ_CHECK(finite(w) && w >= 0.0f && w <= app::kMaxWeight);
    }
    for (float d : {c.flow_delay_s, c.range_delay_s})
      FUZZ_CHECK(finite(d) && d >= 0.0f && d <= app::kMaxSensorDelayS);
    // Counters agree with a decoder fed the same bytes; the App's own frames decode.
    const protocol::DecoderStats& sh = board_.shadow().stats();
    FUZZ_CHECK(app_->counters().frames_ok == sh.frames_ok);
    FUZZ_CHECK(app_->counters().crc_errors == sh.dropped_for(protocol::DropReason::kBadCrc));
    FUZZ_CHECK(board_.tx_decoder().stats().dropped_total() == 0);
    if (board_.tx_refuses()) FUZZ_CHECK(app_->counters().tx_shortfalls == board_.writes);
  }

  FuzzBoard board_;
  app::App app_storage_{board_};
  app::App* const app_ = &app_storage_;
  uint16_t seq_ = 0;
  uint32_t config_id_ = 1;
  uint32_t sensor_seq_ = 0;
  uint64_t sim_us_ = 0;
  bool corrupt_ = false;
  uint8_t corrupt_pos_ = 0, corrupt_how_ = 0;
  uint8_t last_frame_[protocol::kMaxFrameBytes]{};
  size_t last_len_ = 0;
  // Model of what must hold.
  uint64_t last_sensor_us_ = 0;  // MCU time of the last SensorFrame handled (valid or not)
  uint64_t armed_at_us_ = 0;     // MCU time the App became armed
  bool was_armed_ = false;
  bool need_disarm_ = false;  // a failsafe latched and no accepted disarm since
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // A fresh App per input (deterministic: nothing carries over), in static storage: a
  // heap block this size would be mapped and unmapped on every execution.
  alignas(Harness) static unsigned char storage[sizeof(Harness)];
  Harness* h = new (storage) Harness();
  const int rc = h->run(data, size);
  h->~Harness();
  return rc;
}
