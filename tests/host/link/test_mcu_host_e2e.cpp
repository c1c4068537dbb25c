// End to end over a real byte link: the rig side of the protocol against the firmware's
// host board executable (nmpcm-mcu-host) on a pseudo-terminal, both ways of connecting
// it. Hello -> HelloAck (version, schema hash, nonce, boot counter), Ping -> Pong, an MCU
// reset (process restart) answered by a new HelloAck with the next boot counter.
#include <gtest/gtest.h>
#include <signal.h>

#include <optional>

#include "frame_util.hpp"
#include "nmpcm/faults/fault_layer.hpp"
#include "nmpcm/link/process_transport.hpp"
#include "nmpcm/protocol/codec.hpp"

namespace nmpcm::link {
namespace {

using namespace std::chrono_literals;
namespace proto = nmpcm::protocol;

using testing::await;
using testing::send;

proto::Hello hello(uint32_t nonce) {
  proto::Hello h;
  h.protocol_version = proto::kProtocolVersion;
  h.schema_hash = proto::kSchemaHash;
  h.host_nonce = nonce;
  return h;
}

// Hello until HelloAck (the firmware may not be reading yet right after the start).
std::optional<proto::HelloAck> handshake(Transport& t, proto::Decoder& dec, uint32_t nonce) {
  for (int attempt = 0; attempt < 100; ++attempt) {
    send(t, hello(nonce), static_cast<uint16_t>(attempt));
    if (auto ack = await<proto::HelloAck>(t, dec, 50ms)) return ack;
  }
  return std::nullopt;
}

class McuHostE2E : public ::testing::TestWithParam<PtyTransport::ChildEnd> {};

TEST_P(McuHostE2E, HelloPingAndResetOverAPty) {
  LinkOptions opt;
  opt.firmware_host_exe = NMPCM_MCU_HOST_EXE;
  opt.boot_counter = 7;
  auto owned = std::make_unique<PtyTransport>(opt.firmware_host_exe, opt, GetParam());
  PtyTransport& pty = *owned;
  proto::Decoder dec;

  const auto ack = handshake(pty, dec, 0xC0FFEE01u);
  ASSERT_TRUE(ack.has_value()) << "no HelloAck from " << pty.describe();
  EXPECT_EQ(ack->protocol_version, proto::kProtocolVersion);
  EXPECT_EQ(ack->schema_hash, proto::kSchemaHash);
  EXPECT_EQ(ack->host_nonce, 0xC0FFEE01u);
  EXPECT_EQ(ack->boot_counter, 7u);
  EXPECT_EQ(ack->board, static_cast<uint8_t>(proto::Board::kHost));

  proto::Ping ping;
  ping.ping_id = 42;
  ping.host_tx_us = 123456789;
  send(pty, ping, 100);
  const auto pong = await<proto::Pong>(pty, dec, 2000ms);
  ASSERT_TRUE(pong.has_value());
  EXPECT_EQ(pong->ping_id, 42u);
  EXPECT_EQ(pong->host_tx_us, 123456789u);
  EXPECT_LE(pong->mcu_rx_us, pong->mcu_tx_us);
  EXPECT_EQ(dec.stats().dropped_total(), 0u);

  // MCU reset: new process, next boot counter.
  const pid_t before = pty.process().pid();
  ASSERT_TRUE(pty.reset_mcu());
  EXPECT_NE(pty.process().pid(), before);
  proto::Decoder dec2;
  const auto ack2 = handshake(pty, dec2, 0xC0FFEE02u);
  ASSERT_TRUE(ack2.has_value());
  EXPECT_EQ(ack2->boot_counter, 8u);
  EXPECT_EQ(ack2->host_nonce, 0xC0FFEE02u);

  const pid_t pid = pty.process().pid();
  owned.reset();
  EXPECT_NE(::kill(pid, 0), 0) << "nmpcm-mcu-host still running";
}

INSTANTIATE_TEST_SUITE_P(BothChildEnds, McuHostE2E,
                         ::testing::Values(PtyTransport::ChildEnd::kStdioMaster,
                                           PtyTransport::ChildEnd::kDeviceArg));

// open_transport("pty") through a fault layer that corrupts 10 % of the frames both
// ways: the handshake still completes (Hello is resent) and no corrupted frame decodes.
TEST(McuHostE2EFaults, HandshakeSurvivesCorruptionAndEveryBadFrameIsRejected) {
  LinkOptions opt;
  opt.firmware_host_exe = NMPCM_MCU_HOST_EXE;
  faults::FaultLayer layer(open_transport("pty", opt),
                           faults::parse_fault_spec("corrupt:0.1,seed:4"));
  proto::Decoder dec;
  int acks = 0;
  for (uint32_t i = 0; i < 40; ++i) {
    if (handshake(layer, dec, 1000 + i)) ++acks;
  }
  EXPECT_EQ(acks, 40);
  const auto& c = layer.counters();
  EXPECT_GT(c.corrupted[0] + c.corrupted[1], 5u);
  // Downlink: every corrupted HelloAck was dropped by our decoder (a flip can split a
  // frame, so drops >= corrupted).
  EXPECT_GE(dec.stats().dropped_total(), c.corrupted[1]);
  EXPECT_EQ(dec.stats().frames_ok + c.corrupted[1] + c.dropped[1], c.frames[1]);
}

}  // namespace
}  // namespace nmpcm::link
