// The input format of the fuzz_app libFuzzer target (fuzz_app.cpp), shared with the
// seed generator (gen_app_corpus.cpp): every byte string is a valid input, so
// libFuzzer's plain mutators work, and the generator can write sessions that reach
// deep states (armed, NMPC running, failsafe latched).
//
// Header (3 bytes, missing bytes read as 0):
//   setup  bit 0: mode (0 raw bytes, 1 framed records); bits 1-2: kCpuHz index;
//          bits 3-4: kCycleStep index; bit 5: the board's write() refuses every frame
//   chunk  the board's read() returns at most chunk % 64 + 1 bytes per call
//   tstep  raw mode: MCU time advances tstep * 100 us before each chunk
// Raw mode: the rest is the received byte stream, delivered in chunks.
// Framed mode: the rest is a sequence of records, each an Op byte (value % kOpCount)
// and its arguments (below). Messages are encoded by the protocol's own encoder
// (COBS + CRC-32C + the schema's field layout), so they pass the CRC and reach the App's
// handlers; values come from the tables here or raw from the input (NaN, Inf, huge).
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <limits>

namespace nmpcm::fuzz {

enum Op : uint8_t {
  kOpHello = 0,    // flags (bit 0 wrong version, bit 1 wrong schema hash), nonce u32
  kOpConfig,       // see ConfigArgs
  kOpSensor,       // see SensorArgs: a nominal hover frame with chosen fields overridden
  kOpSensorRaw,    // payload_size<SensorFrame>() raw payload bytes
  kOpPing,         // ping_id u32, host_tx_us u32
  kOpAnyRaw,       // type u8 (% 10 + 1), then that type's payload, raw
  kOpGarbage,      // n u8 (% 64 + 1), then n raw bytes sent as they are (not framed)
  kOpCorruptNext,  // pos u8, how u8: the next frame gets bit (how % 8) of byte pos flipped,
                   // or (how % 8 == 7) is cut after pos bytes
  kOpTime,         // sel u8 (kTimeStepUs; last two: raw u16 ms, raw u32 us): MCU time
                   // advances, then the App polls
  kOpSeq,          // seq u16: the frame sequence number of the next frames
  kOpReboot,       // MCU reset: App::boot()
  kOpDup,          // the last frame again, byte for byte
  kOpChunk,        // chunk u8: new read() chunk size (% 64 + 1)
  kOpCount
};

inline constexpr uint32_t kCpuHz[4] = {1000000000u, 0u, 600000000u, 1u};
inline constexpr uint32_t kCycleStep[4] = {1000u, 0u, 20000000u, 0x9E3779B9u};

// Hostile float selector (one byte; 13, 14 and 15 read one more byte or four).
inline constexpr int kHostileCount = 16;

// Config record: flags u8, controller u8, horizon u8, timeout sel u8, ts sel u8, mass sel
// u8; then (flags bit 3) arm u8, (bit 4) weights_valid u8, (bit 5) estimator u8, raw;
// then if weights_valid == 1: base sel u8 (kWeightBase) and count u8 (% 4) x
// (index u8 % 16, hostile float); then (bit 6) flow and range delay sel u8 each
// (kDelayS; the last: hostile float), sensor_delays_valid = 1.
//   flags bit 0 arm, bit 1 weights_valid, bit 2 estimator EKF, bit 6 sensor delays
//   controller: value < 250 ? value % 4 : value (out of range)
//   horizon: value % 24 (0 keep, 21..23 above kMaxHorizon = 20)
inline constexpr uint8_t kCfgArm = 1u << 0;
inline constexpr uint8_t kCfgWeights = 1u << 1;
inline constexpr uint8_t kCfgEkf = 1u << 2;
inline constexpr uint8_t kCfgRawArm = 1u << 3;
inline constexpr uint8_t kCfgRawWeightsValid = 1u << 4;
inline constexpr uint8_t kCfgRawEstimator = 1u << 5;
inline constexpr uint8_t kCfgDelays = 1u << 6;
inline constexpr int kDelaySelCount = 9;  // last: hostile float
inline constexpr float kDelayS[kDelaySelCount - 1] = {
    0.0f, 0.015f, 0.05f, 0.09f, 0.0901f, -0.001f, std::numeric_limits<float>::quiet_NaN(), 0.03f};
inline constexpr int kTimeoutSelCount = 10;  // last: raw u16
inline constexpr uint16_t kTimeoutMs[kTimeoutSelCount - 1] = {0,    50,   40, 100, 200,
                                                              2000, 2001, 1,  39};
inline constexpr int kTsSelCount = 12;  // last: hostile float
inline constexpr float kTsS[kTsSelCount - 1] = {0.0f,
                                                0.02f,
                                                0.01f,
                                                0.002f,
                                                0.1f,
                                                0.05f,
                                                0.0019f,
                                                0.1001f,
                                                std::numeric_limits<float>::quiet_NaN(),
                                                std::numeric_limits<float>::infinity(),
                                                -0.02f};
inline constexpr int kMassSelCount = 10;  // last: hostile float
inline constexpr float kMassKg[kMassSelCount - 1] = {
    0.0f, 2.11f, 0.5f, 5.0f, 0.49f, 5.01f, std::numeric_limits<float>::quiet_NaN(), 1.5f, -1.0f};
inline constexpr int kWeightBaseCount = 3;  // all 1, all 0, all 1e6 (the accepted maximum)

// Sensor record: flags u8, valid sel u8, count u8 (% 5) x (field u8 % kSensorFloats,
// hostile float); then (flags bit 1) raw sensor_seq u32, then (sim dt sel == last) raw u32.
//   flags bit 0: ref_mode attitude; bit 1: raw sensor_seq; bits 2-4: kSimDtUs index;
//   bits 5-7: kMcuDtUs index (MCU time advances this much before the frame arrives)
//   valid sel: < 192 ? kValidPresets[value % 4] : value - 192 (raw bits)
inline constexpr int kSensorFloats = 27;  // accel 3, gyro 3, flow 2, range, truth 12, ref 3+1+2
inline constexpr int64_t kSimDtUs[8] = {20000, 0, -20000, 10000, 1, 5000000, 2000, 0 /*raw*/};
inline constexpr uint32_t kMcuDtUs[8] = {20000, 0, 1000, 49000, 50000, 100000, 10000, 5000};
inline constexpr uint8_t kValidPresets[4] = {
    1u << 3,                            // truth
    (1u << 0) | (1u << 1) | (1u << 2),  // IMU + flow + range (EKF)
    0x0F,                               // everything
    1u << 0,                            // IMU only
};

// Time record selector: the first 8 fixed steps [us], 8 = raw u16 ms, 9 = raw u32 us.
inline constexpr int kTimeSelCount = 10;
inline constexpr uint32_t kTimeStepUs[8] = {1000,  10000,  49000,   50000,
                                            51000, 100000, 1000000, 2100000};

// Builds inputs in this format (the seed generator; tests).
class InputWriter {
 public:
  // Framed mode with the given read() chunk; cpu/cycle indexes into kCpuHz/kCycleStep.
  explicit InputWriter(bool framed = true, uint8_t chunk = 63, uint8_t tstep = 200, uint8_t cpu = 0,
                       uint8_t cycles = 0, bool tx_refuses = false) {
    u8(static_cast<uint8_t>((framed ? 1u : 0u) | (cpu & 3u) << 1 | (cycles & 3u) << 3 |
                            (tx_refuses ? 1u : 0u) << 5));
    u8(chunk);
    u8(tstep);
  }
  void u8(uint8_t v) {
    if (n_ < sizeof(buf_)) buf_[n_++] = v;
  }
  void u16(uint16_t v) {
    u8(static_cast<uint8_t>(v));
    u8(static_cast<uint8_t>(v >> 8));
  }
  void u32(uint32_t v) {
    u16(static_cast<uint16_t>(v));
    u16(static_cast<uint16_t>(v >> 16));
  }
  void bytes(const uint8_t* p, size_t n) {
    for (size_t i = 0; i < n; ++i) u8(p[i]);
  }
  // Records.
  void hello(uint32_t nonce) {
    u8(kOpHello);
    u8(0);
    u32(nonce);
  }
  // controller 0..3, ts/mass/timeout selectors as above, weights: -1 none, else base sel;
  // delays: -1 none, else the flow's delay sel (the range's: range_delay_sel).
  void config(bool arm, uint8_t controller, uint8_t horizon, bool ekf = false,
              uint8_t timeout_sel = 0, uint8_t ts_sel = 0, uint8_t mass_sel = 0, int weights = -1,
              int delays = -1, uint8_t range_delay_sel = 0) {
    u8(kOpConfig);
    u8(static_cast<uint8_t>((arm ? kCfgArm : 0) | (weights >= 0 ? kCfgWeights : 0) |
                            (ekf ? kCfgEkf : 0) | (delays >= 0 ? kCfgDelays : 0)));
    u8(controller);
    u8(horizon);
    u8(timeout_sel);
    u8(ts_sel);
    u8(mass_sel);
    if (weights >= 0) {
      u8(static_cast<uint8_t>(weights));
      u8(0);
    }
    if (delays >= 0) {
      u8(static_cast<uint8_t>(delays));
      u8(range_delay_sel);
    }
  }
  // One field override in a sensor record: field index, hostile selector (0..12 only).
  struct Override {
    uint8_t field;
    uint8_t hostile;
  };
  void sensor(uint8_t valid_sel = 0, uint8_t sim_dt_sel = 0, uint8_t mcu_dt_sel = 0,
              const Override* ov = nullptr, uint8_t n_ov = 0, bool attitude = false) {
    u8(kOpSensor);
    u8(static_cast<uint8_t>((attitude ? 1u : 0u) | (sim_dt_sel & 7u) << 2 |
                            (mcu_dt_sel & 7u) << 5));
    u8(valid_sel);
    u8(n_ov);
    for (uint8_t i = 0; i < n_ov; ++i) {
      u8(ov[i].field);
      u8(ov[i].hostile);
    }
  }
  void time(uint8_t sel) {
    u8(kOpTime);
    u8(sel);
  }
  void ping(uint32_t id) {
    u8(kOpPing);
    u32(id);
    u32(0);
  }
  void op(Op o) { u8(o); }

  const uint8_t* data() const { return buf_; }
  size_t size() const { return n_; }

 private:
  uint8_t buf_[4096]{};
  size_t n_ = 0;
};

}  // namespace nmpcm::fuzz
