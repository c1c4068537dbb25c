// Replays every committed fuzz_app input (tests/fuzz/corpus/app) and every regression
// input (tests/fuzz/regressions/app: crashes the fuzzer found, kept after their fix)
// through the fuzz harness built by g++ against the real nmpcm_app. A violated invariant
// aborts the test binary (the harness's message names it).
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

namespace {

namespace fs = std::filesystem;

// Runs every file of dir; returns how many (a missing directory is a failure, not 0 inputs).
int replay_dir(const std::string& dir) {
  int n = 0;
  if (!fs::is_directory(dir)) {
    ADD_FAILURE() << "no corpus directory " << dir;
    return 0;
  }
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_regular_file()) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  for (const auto& p : files) {
    std::ifstream in(p, std::ios::binary);
    const std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(in)),
                                     std::istreambuf_iterator<char>());
    SCOPED_TRACE(p.string());
    EXPECT_EQ(LLVMFuzzerTestOneInput(bytes.data(), bytes.size()), 0);
    ++n;
  }
  return n;
}

TEST(FuzzAppCorpus, EveryCommittedInputHoldsTheInvariants) {
  EXPECT_GT(replay_dir(NMPCM_FUZZ_APP_CORPUS_DIR), 10);
}

TEST(FuzzAppCorpus, EveryRegressionInputHoldsTheInvariants) {
  // Two inputs are committed (the crashes of FuzzAppRegression below); none replayed is a
  // lost directory, not a pass.
  EXPECT_GE(replay_dir(NMPCM_FUZZ_APP_REGRESSION_DIR), 2);
}

}  // namespace

// Bugs fuzz_app sessions showed, as direct App tests (the inputs are in
// tests/fuzz/regressions/app too).
#include <cfloat>
#include <cmath>

#include "nmpcm/app/app.hpp"
#include "nmpcm/protocol/codec.hpp"

namespace {

using namespace nmpcm;

// A board for push-style tests: the App's output is dropped, the clock is set by hand.
class PushBoard final : public app::Board {
 public:
  size_t read(uint8_t*, size_t) override { return 0; }
  size_t write(const uint8_t*, size_t n) override { return n; }
  uint64_t now_us() override { return now; }
  uint32_t cycles() override { return 0; }
  void set_motors(const float r[4]) override {
    for (int i = 0; i < 4; ++i) motors[i] = r[i];
  }
  app::BoardInfo info() const override { return app::BoardInfo{}; }
  uint64_t now = 1000;
  float motors[4] = {};
};

class EkfSession {
 public:
  EkfSession() { app_.boot(); }
  template <class Msg>
  void send(const Msg& m) {
    uint8_t buf[protocol::kMaxFrameBytes];
    const size_t n = protocol::encode_frame(m, seq_++, buf, sizeof(buf));
    app_.on_bytes(buf, n);
    app_.service();
  }
  void arm(bool on) {
    protocol::Config c{};
    c.config_id = ++id_;
    c.arm = on ? 1 : 0;
    c.estimator = static_cast<uint8_t>(protocol::Estimator::kEkf);
    send(c);
  }
  // One IMU + range frame at rest (1 m), 20 ms after the previous one.
  void frame(float ax = 0.0f) {
    protocol::SensorFrame s{};
    s.sensor_seq = tick_;
    s.sim_time_us = 20000u * ++tick_;
    s.valid = protocol::kValidImu | protocol::kValidRange;
    s.accel_B_mps2[0] = ax;
    s.accel_B_mps2[2] = 9.8f;
    s.range_m = 1.0f;
    s.ref_pos_W_m[2] = 1.0f;
    board_.now += 20000;
    send(s);
  }
  float speed() const {
    const float* x = app_.state_estimate();
    return std::sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8]);
  }
  app::App& app() { return app_; }

 private:
  PushBoard board_;
  app::App app_{board_};
  uint16_t seq_ = 0;
  uint32_t id_ = 0, tick_ = 0;
};

// accel = FLT_MAX (finite) used to go through the EKF: v ~ 1e36 m/s, no failsafe, the
// controller kept flying on it (and after a disarm and re-arm too).
TEST(FuzzAppRegression, EkfIgnoresAnImuSampleNoImuCanProduce) {
  EkfSession s;
  s.arm(true);
  for (int i = 0; i < 3; ++i) s.frame();
  s.frame(FLT_MAX);
  for (int i = 0; i < 3; ++i) s.frame();
  ASSERT_TRUE(s.app().armed());
  EXPECT_LT(s.speed(), 1.0f);
  EXPECT_LT(std::fabs(s.app().state_estimate()[0]), 1.0f);
}

// Re-arming starts the EKF over: what the previous flight left in it does not carry on.
TEST(FuzzAppRegression, RearmStartsTheEkfOver) {
  EkfSession s;
  s.arm(true);
  s.frame();
  for (int i = 0; i < 10; ++i) s.frame(500.0f);  // accepted, but drives v to ~100 m/s
  ASSERT_GT(s.speed(), 10.0f);
  s.arm(false);
  s.arm(true);
  s.frame();
  s.frame();
  ASSERT_TRUE(s.app().armed());
  EXPECT_LT(s.speed(), 1.0f);
}

}  // namespace
