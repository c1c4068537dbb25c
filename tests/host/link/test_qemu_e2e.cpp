// End to end with the Cortex-M7 firmware image under QEMU: open_transport("qemu") starts
// qemu-system-arm -M mps2-an500 -cpu cortex-m7 -icount shift=0 with the image, finds the
// UART0 pty, and the firmware answers Hello with a qemu_m7 HelloAck and Ping with Pong.
// Image: $NMPCM_M7_FIRMWARE, else the build's m7/bin/nmpcm-m7-firmware.elf.
#include <gtest/gtest.h>
#include <signal.h>
#include <unistd.h>

#include <cstdlib>
#include <optional>

#include "frame_util.hpp"
#include "nmpcm/link/process_transport.hpp"
#include "nmpcm/protocol/codec.hpp"

namespace nmpcm::link {
namespace {

using namespace std::chrono_literals;
namespace proto = nmpcm::protocol;

std::string image_path() {
  const char* env = std::getenv("NMPCM_M7_FIRMWARE");
  return env != nullptr && *env != '\0' ? std::string(env) : std::string(NMPCM_M7_FIRMWARE_IMAGE);
}

using testing::await;
using testing::send;

TEST(QemuFirmwareE2E, HelloAckAndPongFromTheCortexM7Image) {
  const std::string image = image_path();
  if (::access(image.c_str(), R_OK) != 0) {
    // A build that makes the image (NMPCM_BUILD_M7) must have it; elsewhere this is a skip.
    if (NMPCM_M7_IMAGE_REQUIRED) FAIL() << "no firmware image at " << image;
    GTEST_SKIP() << "no firmware image at " << image;
  }
  LinkOptions opt;
  opt.qemu_image = image;
  auto link = open_transport("qemu", opt);
  auto* q = static_cast<QemuTransport*>(link.get());
  const pid_t pid = q->process().pid();
  proto::Decoder dec;
  std::optional<proto::HelloAck> ack;
  // QEMU notices the pty open with some delay and drops what the UART sent before: resend.
  for (int attempt = 0; attempt < 40 && !ack; ++attempt) {
    proto::Hello h;
    h.protocol_version = proto::kProtocolVersion;
    h.schema_hash = proto::kSchemaHash;
    h.host_nonce = 0xABCD0000u + static_cast<uint32_t>(attempt);
    send(*link, h, static_cast<uint16_t>(attempt));
    ack = await<proto::HelloAck>(*link, dec, 250ms);
  }
  ASSERT_TRUE(ack.has_value()) << "no HelloAck from " << link->describe() << ": "
                               << q->qemu_output();
  EXPECT_EQ(ack->schema_hash, proto::kSchemaHash);
  EXPECT_EQ(ack->protocol_version, proto::kProtocolVersion);
  EXPECT_EQ(ack->host_nonce & 0xFFFF0000u, 0xABCD0000u);
  EXPECT_EQ(ack->board, static_cast<uint8_t>(proto::Board::kQemuM7));

  proto::Ping ping;
  ping.ping_id = 7;
  ping.host_tx_us = 99;
  std::optional<proto::Pong> pong;
  for (int attempt = 0; attempt < 5 && !pong; ++attempt) {
    send(*link, ping, static_cast<uint16_t>(100 + attempt));
    pong = await<proto::Pong>(*link, dec, 500ms);
  }
  ASSERT_TRUE(pong.has_value());
  EXPECT_EQ(pong->ping_id, 7u);
  EXPECT_EQ(pong->host_tx_us, 99u);
  EXPECT_LE(pong->mcu_rx_us, pong->mcu_tx_us);

  link.reset();
  EXPECT_NE(::kill(pid, 0), 0) << "qemu still running";
}

}  // namespace
}  // namespace nmpcm::link
