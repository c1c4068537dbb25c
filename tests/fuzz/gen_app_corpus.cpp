// Seed inputs for fuzz_app (format: app_input.hpp): valid sessions (Hello, Config, arm,
// sensor frames) for each controller and estimator, the failsafe paths (NaN, timeout,
// re-arm), and the same kind of session as a raw byte stream of real frames.
//   fuzz_app_gen_corpus DIR     writes DIR/seed-*.bin, prints their names
#include <cstdint>
#include <cstdio>
#include <string>

#include "app_input.hpp"
#include "nmpcm/protocol/codec.hpp"

namespace {

using nmpcm::fuzz::InputWriter;
using Ov = InputWriter::Override;

bool write_file(const std::string& dir, const std::string& name, const InputWriter& w) {
  const std::string path = dir + "/seed-" + name + ".bin";
  FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) return false;
  const bool ok = std::fwrite(w.data(), 1, w.size(), f) == w.size();
  std::fclose(f);
  std::printf("%s\n", path.c_str());
  return ok;
}

// Hello, Config (arm), n hover frames, disarm.
InputWriter session(uint8_t controller, bool ekf, int frames, uint8_t horizon = 0) {
  InputWriter w;
  w.hello(0x1234u);
  w.config(true, controller, horizon, ekf);
  for (int i = 0; i < frames; ++i) w.sensor(ekf ? 1 : 0);
  w.config(false, controller, 0, ekf);
  return w;
}

// Raw-mode stream of real frames: Hello, Config (arm, PID), n SensorFrames, Ping.
InputWriter raw_session(int frames, uint8_t chunk, uint8_t tstep) {
  using namespace nmpcm::protocol;
  InputWriter w(false, chunk, tstep);
  uint8_t buf[kMaxFrameBytes];
  uint16_t seq = 0;
  Hello h{};
  h.protocol_version = kProtocolVersion;
  h.schema_hash = kSchemaHash;
  h.host_nonce = 7;
  w.bytes(buf, encode_frame(h, seq++, buf, sizeof(buf)));
  Config c{};
  c.config_id = 1;
  c.arm = 1;
  w.bytes(buf, encode_frame(c, seq++, buf, sizeof(buf)));
  for (int i = 0; i < frames; ++i) {
    SensorFrame s{};
    s.sensor_seq = static_cast<uint32_t>(i);
    s.sim_time_us = static_cast<uint64_t>(i) * 20000u;
    s.valid = kValidTruth;
    s.truth_state[2] = 1.0f;
    s.ref_pos_W_m[2] = 1.5f;
    w.bytes(buf, encode_frame(s, seq++, buf, sizeof(buf)));
  }
  Ping p{};
  p.ping_id = 3;
  w.bytes(buf, encode_frame(p, seq++, buf, sizeof(buf)));
  return w;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s DIR\n", argv[0]);
    return 2;
  }
  const std::string dir = argv[1];
  bool ok = true;
  ok &= write_file(dir, "pid-truth", session(0, false, 12));
  ok &= write_file(dir, "nmpc-pid-truth", session(1, false, 6, 10));
  ok &= write_file(dir, "nmpc-full-ekf", session(2, true, 6, 8));
  ok &= write_file(dir, "hold", session(3, false, 4));
  {  // NaN in the truth state while armed: failsafe; re-arm refused until a disarm.
    InputWriter w;
    w.hello(1);
    w.config(true, 0, 0);
    for (int i = 0; i < 3; ++i) w.sensor(0);
    const Ov nan_z[] = {{11, 0}};  // truth_state[2] = NaN
    w.sensor(0, 0, 0, nan_z, 1);
    w.config(true, 0, 0);   // refused: needs a disarm first
    w.config(false, 0, 0);  // disarm
    w.config(true, 0, 0);   // re-arm
    w.sensor(0);
    write_file(dir, "nan-failsafe-rearm", w);
  }
  {  // Inf in the gyro with the EKF, huge reference, and -0 / denormals.
    InputWriter w;
    w.config(true, 0, 0, true);
    w.sensor(1);
    const Ov ov[] = {{3, 2}, {21, 6}, {8, 8}};
    w.sensor(1, 0, 0, ov, 3);
    const Ov big[] = {{21, 4}};
    w.sensor(2, 0, 0, big, 1);
    ok &= write_file(dir, "ekf-inf-huge", w);
  }
  {  // Armed, then the frames stop: the sensor timeout latches.
    InputWriter w;
    w.config(true, 0, 0);
    w.sensor(0);
    w.sensor(0);
    w.time(3);  // 50 ms
    w.time(5);  // 100 ms
    w.sensor(0);
    ok &= write_file(dir, "sensor-timeout", w);
  }
  {  // Out-of-order and repeated sample times, attitude mode, late frames.
    InputWriter w;
    w.config(true, 0, 0, false, 3 /*100 ms*/);
    w.sensor(0, 0, 0);
    w.sensor(0, 1, 0);  // same sim time
    w.sensor(0, 2, 0);  // back in time
    w.sensor(0, 0, 3, nullptr, 0, true);
    w.sensor(0, 5, 4);  // 5 s gap in sim time, 50 ms in MCU time
    ok &= write_file(dir, "out-of-order", w);
  }
  {  // Configs refused for every reason, then accepted limits.
    InputWriter w;
    w.config(false, 0, 23);                          // bad horizon
    w.config(false, 0, 0, false, 6);                 // timeout 2001 ms
    w.config(false, 0, 0, false, 0, 6);              // ts 0.0019
    w.config(false, 0, 0, false, 0, 8);              // ts NaN
    w.config(false, 0, 0, false, 0, 0, 6);           // mass NaN
    w.config(false, 0, 0, false, 0, 0, 4);           // mass 0.49
    w.config(false, 0, 0, false, 2, 1);              // timeout 40 ms < 2 * 20 ms: accepted (= 2 ts)
    w.config(false, 0, 0, true, 0, 0, 0, -1, 4, 0);  // flow delay 90.1 ms
    w.config(false, 0, 0, true, 0, 0, 0, -1, 0, 6);  // range delay NaN
    w.config(false, 0, 0, true, 0, 0, 0, -1, 5, 0);  // flow delay -1 ms
    w.config(true, 1, 20, false, 5, 4, 3, 2);        // N = 20, ts 0.1, timeout 2 s, mass 5, W = 1e6
    w.config(true, 1, 20, true, 5, 4, 3, 2, 3, 3);   // and the EKF's delays at 90 ms
    w.sensor(0, 0, 0);
    w.sensor(0, 0, 0);
    ok &= write_file(dir, "config-limits", w);
  }
  {  // Corruption, garbage, duplicates, frame seq jumps, a reboot, Ping.
    InputWriter w(true, 0 /*1-byte reads*/);
    w.hello(9);
    w.op(nmpcm::fuzz::kOpCorruptNext);
    w.u8(5);
    w.u8(3);
    w.config(true, 0, 0);
    w.op(nmpcm::fuzz::kOpGarbage);
    w.u8(3);
    w.u8(0x11);
    w.u8(0x00);
    w.u8(0x22);
    w.u8(0x00);
    w.config(true, 0, 0);
    w.op(nmpcm::fuzz::kOpDup);
    w.op(nmpcm::fuzz::kOpSeq);
    w.u16(0xFFFF);
    w.sensor(0);
    w.ping(77);
    w.op(nmpcm::fuzz::kOpReboot);
    w.sensor(0);
    ok &= write_file(dir, "link-damage-reboot", w);
  }
  {  // A board whose write() refuses everything, cpu_hz 0, cycles wrapping.
    InputWriter w(true, 63, 0, 1, 3, true);
    w.hello(2);
    w.config(true, 1, 5);
    w.sensor(0);
    w.sensor(0);
    ok &= write_file(dir, "tx-refused-cpu0", w);
  }
  ok &= write_file(dir, "raw-session", raw_session(6, 63, 200));
  ok &= write_file(dir, "raw-session-1byte", raw_session(3, 0, 1));
  return ok ? 0 : 1;
}
