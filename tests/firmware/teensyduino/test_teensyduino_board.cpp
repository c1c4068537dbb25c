// The Teensyduino glue (firmware/boards/teensy41/teensyduino/src) over a fake of the
// core calls it makes (fake_arduino.hpp: simulated time, a USB transmit buffer the host
// can stop emptying): the USB port never blocks the loop, and the ESCs are at the stop
// pulse before Serial.begin() waits for the host.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <vector>

#include "fake_arduino.hpp"
#include "firmware_test_util.hpp"
#include "nmpcm/app/app.hpp"
#include "nmpcm_teensyduino.hpp"
#include "teensyduino_board.hpp"

namespace {

using fake_arduino::fake;
using nmpcm::boards::teensy41::EscConfig;
using nmpcm::boards::teensy41::TeensyduinoBoard;
namespace protocol = nmpcm::protocol;
namespace test = nmpcm::test;

class TeensyduinoGlue : public ::testing::Test {
 protected:
  void SetUp() override { fake_arduino::reset(); }
};

// The stop pulse: 1000 us of the 2500 us period at 12 bits.
constexpr int kStopDuty = 1638;

TEST_F(TeensyduinoGlue, EscsAtStopPulseBeforeSerialBeginWaits) {
  nmpcm::boards::teensy41::teensyduino_setup();
  const auto& f = fake();
  ASSERT_EQ(f.begin_calls, 1);
  EXPECT_GE(f.now_us, fake_arduino::kBeginWaitUs);  // the fake's begin() did wait
  EXPECT_EQ(f.resolution_at_begin, 12u);
  for (uint8_t pin : EscConfig{}.pins) {
    ASSERT_EQ(f.pins_at_begin.count(pin), 1u) << "pin " << int(pin);
    const auto& p = f.pins_at_begin.at(pin);
    EXPECT_EQ(p.analog, kStopDuty) << "pin " << int(pin);
    EXPECT_FLOAT_EQ(p.frequency_hz, 400.0f) << "pin " << int(pin);
  }
  EXPECT_EQ(f.timeout_ms, 0u);  // readBytes() never waits afterwards
}

TEST_F(TeensyduinoGlue, ReadTakesPendingBytesUpToCapacityInOneCallWithoutWaiting) {
  TeensyduinoBoard board;
  board.begin();
  uint8_t buf[64];
  EXPECT_EQ(board.read(buf, sizeof(buf)), 0u);
  EXPECT_EQ(fake().readbytes_calls, 0);  // nothing pending: no readBytes() at all
  std::vector<uint8_t> bytes(100);
  for (size_t i = 0; i < bytes.size(); ++i) bytes[i] = static_cast<uint8_t>(i + 1);
  fake().host_send(bytes);
  ASSERT_EQ(board.read(buf, sizeof(buf)), 64u);
  EXPECT_EQ(fake().readbytes_calls, 1);
  EXPECT_EQ(buf[0], 1);
  EXPECT_EQ(buf[63], 64);
  ASSERT_EQ(board.read(buf, sizeof(buf)), 36u);
  EXPECT_EQ(buf[35], 100);
  EXPECT_EQ(fake().readbytes_calls, 2);
  EXPECT_EQ(fake().read_waits, 0);
}

TEST_F(TeensyduinoGlue, FrameThatDoesNotFitIsRefusedWholeAndTheRestArrivesIntact) {
  TeensyduinoBoard board;
  board.begin();
  fake().host_reading = false;
  const std::vector<uint8_t> frame = test::encode(protocol::Pong{});
  // The core's buffers first, then the glue's queue; then refusals.
  size_t accepted = 0, refused = 0;
  for (int i = 0; i < 1000; ++i) {
    const size_t n = board.write(frame.data(), frame.size());
    ASSERT_TRUE(n == 0 || n == frame.size()) << "partial acceptance " << n;
    (n == 0 ? refused : accepted) += 1;
  }
  EXPECT_EQ(fake().blocking_writes, 0);
  EXPECT_GT(refused, 0u);
  EXPECT_EQ(accepted * frame.size(), fake().usb_tx.size() + board.tx_queued());
  EXPECT_LE(board.tx_queued(), TeensyduinoBoard::kTxQueueBytes);
  // The host reads again: the queue drains on the next read() and only whole frames arrive.
  uint8_t buf[64];
  while (board.tx_queued() > 0) {
    fake().host_read();
    (void)board.read(buf, sizeof(buf));
  }
  fake().host_read();
  test::FrameSink sink;
  sink.feed(fake().host_rx.data(), fake().host_rx.size());
  EXPECT_EQ(sink.frames().size(), accepted);
  EXPECT_EQ(sink.stats().dropped_total(), 0u);
  EXPECT_EQ(fake().blocking_writes, 0);
}

// 1 kHz SensorFrames while the host has stopped reading the port: every loop pass stays
// within the board's service bound (no write that could wait), the commands still reach
// the ESCs, the lost frames are counted, and the sensor timeout latches on time.
TEST_F(TeensyduinoGlue, FullUsbTransmitBufferCostsNoMoreThanTheServiceBound) {
  TeensyduinoBoard board;
  board.begin();
  nmpcm::app::App app(board);
  app.boot();
  uint16_t seq = 0;
  auto send = [&](const auto& msg) { fake().host_send(test::encode(msg, seq++)); };
  uint64_t worst_pass_us = 0;
  auto pass = [&] {
    const uint64_t t0 = fake().now_us;
    app.poll();
    board.set_led(app.armed());
    worst_pass_us = std::max(worst_pass_us, fake().now_us - t0);
    fake().now_us += 20;  // the rest of Arduino's loop (yield())
  };
  send(test::arm_config(protocol::ControllerKind::kPid));
  for (int i = 0; i < 5; ++i) pass();
  ASSERT_TRUE(app.armed());

  fake().host_reading = false;
  const uint64_t start_us = fake().now_us;
  uint32_t frames = 0;
  uint64_t next_frame_us = start_us;
  const int escs_before = fake().pins[EscConfig{}.pins[0]].analog_writes;
  while (fake().now_us < start_us + 300000) {
    if (fake().now_us >= next_frame_us) {
      send(test::hover_frame(frames, uint64_t{frames} * 1000u));
      ++frames;
      next_frame_us += 1000;
    }
    pass();
  }
  EXPECT_EQ(fake().blocking_writes, 0);
  EXPECT_EQ(fake().read_waits, 0);
  EXPECT_LE(worst_pass_us, TeensyduinoBoard::kServiceBoundUs);
  EXPECT_TRUE(app.armed());
  EXPECT_EQ(app.counters().control_ticks, frames);
  EXPECT_GE(fake().pins[EscConfig{}.pins[0]].analog_writes - escs_before, static_cast<int>(frames));
  EXPECT_GT(app.counters().tx_shortfalls, 0u);  // the queue overflowed and said so
  EXPECT_LE(board.tx_queued(), TeensyduinoBoard::kTxQueueBytes);

  // Frames stop: the failsafe latches no later than the timeout after the last one.
  const uint64_t last_frame_us = app.last_valid_sensor_us();
  while (fake().now_us < last_frame_us + 100000 && app.armed()) pass();
  ASSERT_EQ(app.failsafe(), protocol::FailsafeReason::kSensorTimeout);
  EXPECT_LE(app.failsafe_time_us(), last_frame_us + 1000u * nmpcm::app::kDefaultSensorTimeoutMs);
  for (uint8_t pin : EscConfig{}.pins) EXPECT_EQ(fake().pins[pin].analog, kStopDuty);
  EXPECT_EQ(fake().blocking_writes, 0);
  EXPECT_LE(worst_pass_us, TeensyduinoBoard::kServiceBoundUs);
}

}  // namespace
