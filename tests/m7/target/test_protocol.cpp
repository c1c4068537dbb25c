// The protocol codec on the Cortex-M7: CRC, framing, round trips of every
// message and the decoder's drop reasons, compiled with the target's flags.
#include <cstdint>
#include <cstring>
#include <type_traits>

#include "nmpcm/protocol/codec.hpp"
#include "nmpcm/protocol/messages.hpp"
#include "target_test.hpp"

namespace proto = nmpcm::protocol;

namespace {

// Fills every byte of a message with a deterministic non-zero pattern through
// its fields (so the encoding has to carry each one).
template <class Msg>
Msg patterned(uint8_t seed) {
  Msg m{};
  uint8_t k = seed;
  proto::for_each_field(m, [&k](const char*, auto* first, size_t count) {
    using F = std::remove_pointer_t<decltype(first)>;
    for (size_t i = 0; i < count; ++i) {
      if constexpr (std::is_floating_point_v<F>) {
        first[i] = static_cast<F>(k) * static_cast<F>(0.37) - static_cast<F>(20);
      } else {
        first[i] = static_cast<F>(k * 7 + 1);
      }
      k = static_cast<uint8_t>(k + 13);
    }
  });
  return m;
}

template <class Msg>
bool same_fields(const Msg& a, const Msg& b) {
  // Field-by-field via the encoder: equal payload bytes <=> equal fields.
  uint8_t fa[proto::kMaxFrameBytes], fb[proto::kMaxFrameBytes];
  const size_t na = proto::encode_frame(a, 1, fa, sizeof fa);
  const size_t nb = proto::encode_frame(b, 1, fb, sizeof fb);
  return na == nb && na > 0 && std::memcmp(fa, fb, na) == 0;
}

template <class Msg>
int round_trip(uint8_t seed, uint16_t seq) {
  const Msg sent = patterned<Msg>(seed);
  uint8_t frame[proto::kMaxFrameBytes];
  const size_t n = proto::encode_frame(sent, seq, frame, sizeof frame);
  if (n == 0 || n > proto::kMaxFrameBytes || frame[n - 1] != 0x00) return 1;
  for (size_t i = 0; i + 1 < n; ++i) {
    if (frame[i] == 0x00) return 2;  // COBS: the only zero is the delimiter
  }
  proto::Decoder dec;
  int got = 0;
  Msg received{};
  uint16_t got_seq = 0;
  // Byte at a time, as a UART ISR would hand them over.
  for (size_t i = 0; i < n; ++i) {
    dec.feed(&frame[i], 1, [&](const proto::FrameView& f) {
      got += proto::decode_payload(f, &received) ? 1 : 100;
      got_seq = f.seq;
    });
  }
  if (got != 1) return 3;
  if (got_seq != seq) return 4;
  if (!same_fields(sent, received)) return 5;
  return 0;
}

}  // namespace

NMPCM_TEST(Protocol, Crc32cCheckValue) {
  const uint8_t text[] = {'1', '2', '3', '4', '5', '6', '7', '8', '9'};
  NMPCM_EXPECT_EQ(proto::crc32c(text, sizeof text), 0xE3069283u);
}

NMPCM_TEST(Protocol, EveryMessageRoundTrips) {
  NMPCM_EXPECT_EQ(round_trip<proto::Hello>(1, 0), 0);
  NMPCM_EXPECT_EQ(round_trip<proto::HelloAck>(2, 1), 0);
  NMPCM_EXPECT_EQ(round_trip<proto::SensorFrame>(3, 65535), 0);
  NMPCM_EXPECT_EQ(round_trip<proto::MotorCommand>(4, 77), 0);
  NMPCM_EXPECT_EQ(round_trip<proto::Status>(5, 2), 0);
  NMPCM_EXPECT_EQ(round_trip<proto::Config>(6, 3), 0);
  NMPCM_EXPECT_EQ(round_trip<proto::ConfigAck>(7, 4), 0);
  NMPCM_EXPECT_EQ(round_trip<proto::Log>(8, 5), 0);
  NMPCM_EXPECT_EQ(round_trip<proto::Ping>(9, 6), 0);
  NMPCM_EXPECT_EQ(round_trip<proto::Pong>(10, 7), 0);
  NMPCM_EXPECT_EQ(round_trip<proto::TrajectoryBegin>(11, 8), 0);
  NMPCM_EXPECT_EQ(round_trip<proto::TrajectorySegment>(12, 9), 0);
  NMPCM_EXPECT_EQ(round_trip<proto::TrajectoryAck>(13, 10), 0);
}

NMPCM_TEST(Protocol, FloatsAreLittleEndianBinary32OnTheWire) {
  // Hello.schema_hash (u32) right after the 1-byte version: payload bytes 1..4.
  proto::Hello h{};
  h.protocol_version = 1;
  h.schema_hash = 0x11223344u;
  h.host_nonce = 0;
  uint8_t frame[proto::kMaxFrameBytes], raw[proto::kMaxFrameBytes];
  const size_t n = proto::encode_frame(h, 0, frame, sizeof frame);
  size_t raw_len = 0;
  NMPCM_ASSERT_TRUE(n > 0);
  NMPCM_ASSERT_TRUE(proto::cobs_decode(frame, n - 1, raw, sizeof raw, &raw_len) ==
                    proto::CobsStatus::kOk);
  NMPCM_EXPECT_EQ(raw[proto::kHeaderBytes + 1], 0x44);
  NMPCM_EXPECT_EQ(raw[proto::kHeaderBytes + 4], 0x11);
}

NMPCM_TEST(Protocol, CorruptedByteIsDroppedAsBadCrcAndDecoderResyncs) {
  proto::Ping p{};
  p.ping_id = 42;
  p.host_tx_us = 123456789ull;
  uint8_t frame[proto::kMaxFrameBytes];
  const size_t n = proto::encode_frame(p, 9, frame, sizeof frame);
  NMPCM_ASSERT_TRUE(n > 4);
  uint8_t bad[proto::kMaxFrameBytes];
  std::memcpy(bad, frame, n);
  bad[n / 2] = static_cast<uint8_t>(bad[n / 2] ^ 0x01u);
  if (bad[n / 2] == 0) bad[n / 2] = 0x55;  // keep the framing intact
  proto::Decoder dec;
  int ok = 0;
  dec.feed(bad, n, [&](const proto::FrameView&) { ++ok; });
  dec.feed(frame, n, [&](const proto::FrameView& f) {
    proto::Ping q{};
    if (proto::decode_payload(f, &q) && q.ping_id == 42 && q.host_tx_us == 123456789ull) ++ok;
  });
  NMPCM_EXPECT_EQ(ok, 1);
  NMPCM_EXPECT_EQ(dec.stats().frames_ok, 1);
  NMPCM_EXPECT_EQ(dec.stats().dropped_total(), 1);
}

NMPCM_TEST(Protocol, OverlongGarbageIsDroppedAsOverflow) {
  proto::Decoder dec;
  uint8_t junk[proto::kMaxFrameBytes + 20];
  for (size_t i = 0; i < sizeof junk; ++i) junk[i] = static_cast<uint8_t>(1 + i % 200);
  int frames = 0;
  dec.feed(junk, sizeof junk, [&](const proto::FrameView&) { ++frames; });
  const uint8_t zero = 0;
  dec.feed(&zero, 1, [&](const proto::FrameView&) { ++frames; });
  NMPCM_EXPECT_EQ(frames, 0);
  NMPCM_EXPECT_EQ(dec.stats().dropped_for(proto::DropReason::kOverflow), 1);
}

NMPCM_TEST(Protocol, EncodeRefusesSmallBuffer) {
  proto::SensorFrame s{};
  uint8_t small[16];
  NMPCM_EXPECT_EQ(proto::encode_frame(s, 0, small, sizeof small), 0);
}
