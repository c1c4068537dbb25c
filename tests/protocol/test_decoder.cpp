// Unit tests of the streaming Decoder: malformed input of every class,
// garbage, chunking, random corruption.
#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <vector>

#include "nmpcm/protocol/codec.hpp"
#include "protocol_test_util.hpp"

namespace nmpcm::protocol {
namespace {

using Bytes = std::vector<uint8_t>;

using test::hand_frame;

// A frame, what it should decode to, for comparisons.
struct Seen {
  MsgType type;
  uint16_t seq;
  Bytes payload;
  bool operator==(const Seen& o) const {
    return type == o.type && seq == o.seq && payload == o.payload;
  }
};

std::vector<Seen> feed_all(Decoder* dec, const Bytes& data, size_t chunk = 0) {
  std::vector<Seen> seen;
  auto on = [&](const FrameView& f) {
    seen.push_back({f.type, f.seq, Bytes(f.payload, f.payload + f.payload_len)});
  };
  if (chunk == 0) {
    dec->feed(data.data(), data.size(), on);
  } else {
    for (size_t i = 0; i < data.size(); i += chunk) {
      dec->feed(data.data() + i, std::min(chunk, data.size() - i), on);
    }
  }
  return seen;
}

Bytes ping_payload(uint32_t id) {
  Bytes p(12, 0x42);
  p[0] = uint8_t(id);
  p[1] = uint8_t(id >> 8);
  return p;
}

Bytes good_ping(uint16_t seq) {
  Ping p;
  p.ping_id = seq;
  p.host_tx_us = 1000u * seq;
  return test::encode(p, seq);
}

TEST(Decoder, HandFrameMatchesEncoder) {
  // The hand builder and encode_frame agree, so the malformed cases below
  // differ from a valid frame only in what they break.
  Ping p;
  p.ping_id = 0x4242002A;  // little-endian bytes 2A 00 42 42
  p.host_tx_us = 0x4242424242424242ull;
  Bytes payload = ping_payload(0x2A);
  EXPECT_EQ(hand_frame(kProtocolVersion, 9, 5, 12, payload), test::encode(p, 5));
}

TEST(Decoder, BadCrc) {
  Decoder dec;
  EXPECT_TRUE(feed_all(&dec, hand_frame(kProtocolVersion, 9, 1, 12, ping_payload(1), 1)).empty());
  // Corrupt a payload byte after the CRC was computed.
  // Corrupt a payload byte of an encoded frame without zero bytes in its
  // payload, so the byte hit is data, not a COBS code.
  Ping p;
  p.ping_id = 0x11223344u;
  p.host_tx_us = 0x1122334455667788ull;
  Bytes f = test::encode(p, 3);
  ASSERT_EQ(f[7], 0x44);  // codes at [0], [4], [6]: header 01 09 03 | 00 0C | 00 payload...
  f[7] ^= 0x10;
  EXPECT_TRUE(feed_all(&dec, f).empty());
  EXPECT_EQ(dec.stats().dropped_for(DropReason::kBadCrc), 2u);
  EXPECT_EQ(dec.stats().frames_ok, 0u);
  EXPECT_EQ(dec.stats().dropped_total(), 2u);
}

TEST(Decoder, BadLength) {
  Decoder dec;
  // payload_len agrees with the bytes but not with Ping's size.
  EXPECT_TRUE(feed_all(&dec, hand_frame(kProtocolVersion, 9, 1, 11, Bytes(11, 1))).empty());
  EXPECT_TRUE(feed_all(&dec, hand_frame(kProtocolVersion, 9, 1, 13, Bytes(13, 1))).empty());
  // payload_len disagrees with the bytes present.
  EXPECT_TRUE(feed_all(&dec, hand_frame(kProtocolVersion, 9, 1, 12, Bytes(13, 1))).empty());
  EXPECT_TRUE(feed_all(&dec, hand_frame(kProtocolVersion, 9, 1, 12, Bytes(11, 1))).empty());
  // Shorter than a header + CRC.
  EXPECT_TRUE(feed_all(&dec, {0x04, 0x01, 0x09, 0x01, 0x00}).empty());
  EXPECT_EQ(dec.stats().dropped_for(DropReason::kBadLength), 5u);
  EXPECT_EQ(dec.stats().dropped_total(), 5u);
}

TEST(Decoder, UnknownType) {
  Decoder dec;
  for (uint8_t t : {uint8_t{0}, uint8_t{14}, uint8_t{200}, uint8_t{255}}) {
    EXPECT_TRUE(feed_all(&dec, hand_frame(kProtocolVersion, t, 1, 12, ping_payload(1))).empty());
  }
  EXPECT_EQ(dec.stats().dropped_for(DropReason::kUnknownType), 4u);
  EXPECT_EQ(dec.stats().dropped_total(), 4u);
}

TEST(Decoder, VersionMismatch) {
  Decoder dec;
  EXPECT_TRUE(feed_all(&dec, hand_frame(kProtocolVersion + 1, 9, 1, 12, ping_payload(1))).empty());
  EXPECT_TRUE(feed_all(&dec, hand_frame(0, 9, 1, 12, ping_payload(1))).empty());
  EXPECT_EQ(dec.stats().dropped_for(DropReason::kVersionMismatch), 2u);
  EXPECT_EQ(dec.stats().dropped_total(), 2u);
}

TEST(Decoder, OverflowDiscardsToNextDelimiterThenRecovers) {
  Decoder dec;
  Bytes data(3 * kMaxFrameBytes, 0x7E);  // far longer than any frame, no delimiter
  data.push_back(0x00);
  const Bytes ok = good_ping(8);
  data.insert(data.end(), ok.begin(), ok.end());
  const auto seen = feed_all(&dec, data, 17);
  ASSERT_EQ(seen.size(), 1u);
  EXPECT_EQ(seen[0].seq, 8);
  EXPECT_EQ(dec.stats().dropped_for(DropReason::kOverflow), 1u);
  EXPECT_EQ(dec.stats().dropped_total(), 1u);
  EXPECT_EQ(dec.stats().bytes, data.size());
}

TEST(Decoder, ExactlyMaxFrameIsNotOverflow) {
  // The longest legal encoded frame fits the buffer.
  Config c;
  std::mt19937_64 rng(1);
  test::randomise(&c, rng);
  Decoder dec;
  EXPECT_EQ(feed_all(&dec, test::encode(c, 1)).size(), 1u);
  Bytes longest(kMaxFrameBytes - 1, 0x01);
  longest.push_back(0x00);
  feed_all(&dec, longest);
  EXPECT_EQ(dec.stats().dropped_for(DropReason::kOverflow), 0u);
  Bytes too_long(kMaxFrameBytes, 0x01);
  too_long.push_back(0x00);
  feed_all(&dec, too_long);
  EXPECT_EQ(dec.stats().dropped_for(DropReason::kOverflow), 1u);
}

TEST(Decoder, BadCobs) {
  Decoder dec;
  EXPECT_TRUE(feed_all(&dec, {0x09, 0x01, 0x02, 0x00}).empty());
  Bytes f = good_ping(2);
  f[0] = 0xFE;  // first code byte points past the end
  EXPECT_TRUE(feed_all(&dec, f).empty());
  EXPECT_EQ(dec.stats().dropped_for(DropReason::kBadCobs), 2u);
}

TEST(Decoder, EmptyFramesAreNotDrops) {
  Decoder dec;
  Bytes data = {0x00, 0x00, 0x00};
  const Bytes ok = good_ping(1);
  data.insert(data.end(), ok.begin(), ok.end());
  data.push_back(0x00);
  EXPECT_EQ(feed_all(&dec, data).size(), 1u);
  EXPECT_EQ(dec.stats().empty_frames, 4u);
  EXPECT_EQ(dec.stats().dropped_total(), 0u);
}

TEST(Decoder, GarbageBeforeAndBetweenFrames) {
  std::mt19937 rng(99);
  Bytes data;
  std::vector<uint16_t> sent;
  for (uint16_t i = 0; i < 20; ++i) {
    // Random garbage (zeros included), ended by a delimiter as a real
    // resync would be; then a valid frame.
    const size_t g = rng() % 300;
    for (size_t k = 0; k < g; ++k) data.push_back(uint8_t(rng()));
    data.push_back(0x00);
    const Bytes f = good_ping(i);
    data.insert(data.end(), f.begin(), f.end());
    sent.push_back(i);
  }
  for (size_t chunk : {size_t{0}, size_t{1}, size_t{7}, size_t{64}}) {
    Decoder dec;
    const auto seen = feed_all(&dec, data, chunk);
    ASSERT_EQ(seen.size(), sent.size()) << chunk;
    for (size_t i = 0; i < seen.size(); ++i) EXPECT_EQ(seen[i].seq, sent[i]);
    EXPECT_EQ(dec.stats().frames_ok, sent.size());
  }
}

TEST(Decoder, GarbageWithoutDelimiterCostsOnlyTheNextFrame) {
  Bytes data = {0x13, 0x37, 0x99};
  for (uint16_t i = 0; i < 3; ++i) {
    const Bytes f = good_ping(i);
    data.insert(data.end(), f.begin(), f.end());
  }
  Decoder dec;
  const auto seen = feed_all(&dec, data);
  ASSERT_EQ(seen.size(), 2u);
  EXPECT_EQ(seen[0].seq, 1);
  EXPECT_EQ(seen[1].seq, 2);
  EXPECT_EQ(dec.stats().dropped_total(), 1u);
}

TEST(Decoder, OneByteChunksAndTenFramesAtOnce) {
  std::mt19937_64 rng(5);
  Bytes data;
  std::vector<Seen> expect;
  uint16_t seq = 0;
  for (int round = 0; round < 2; ++round) {
    for_each_message_type([&](auto proto) {
      using Msg = decltype(proto);
      Msg m;
      test::randomise(&m, rng);
      const Bytes f = test::encode(m, seq);
      data.insert(data.end(), f.begin(), f.end());
      Bytes payload(payload_size<Msg>());
      detail::encode_fields(m, payload.data());
      expect.push_back({Msg::kType, seq, payload});
      ++seq;
    });
  }
  ASSERT_GE(expect.size(), 10u);
  Decoder whole, bytewise, odd;
  EXPECT_EQ(feed_all(&whole, data), expect);
  EXPECT_EQ(feed_all(&bytewise, data, 1), expect);
  EXPECT_EQ(feed_all(&odd, data, 13), expect);
  EXPECT_EQ(bytewise.stats().frames_ok, expect.size());
  EXPECT_EQ(bytewise.stats().bytes, data.size());
}

TEST(Decoder, ResetForgetsPartialFrameAndCounters) {
  Decoder dec;
  const Bytes f = good_ping(4);
  feed_all(&dec, Bytes(f.begin(), f.begin() + 5));
  dec.reset();
  EXPECT_EQ(dec.stats().bytes, 0u);
  EXPECT_EQ(feed_all(&dec, f).size(), 1u);
  EXPECT_EQ(dec.stats().dropped_total(), 0u);
  feed_all(&dec, Bytes(f.begin(), f.begin() + 5));
  dec.discard_partial();
  EXPECT_EQ(feed_all(&dec, f).size(), 1u);
  EXPECT_EQ(dec.stats().frames_ok, 2u);
}

// Random corruption of valid frames (bit flips, byte replacements, inserted
// and deleted bytes): whatever the decoder accepts is exactly a frame that was
// sent, never an altered one.
TEST(Decoder, NoCorruptedFrameIsEverAcceptedWithDifferentContent) {
  std::mt19937_64 rng(2024);
  size_t accepted = 0, corrupted = 0;
  Decoder dec;
  for (int trial = 0; trial < 20000; ++trial) {
    SensorFrame s;
    test::randomise(&s, rng);
    const uint16_t seq = uint16_t(trial);
    const Bytes clean = test::encode(s, seq);
    Bytes payload(payload_size<SensorFrame>());
    detail::encode_fields(s, payload.data());
    const Seen truth{MsgType::kSensorFrame, seq, payload};
    Bytes f = clean;
    const int edits = 1 + int(rng() % 4);
    for (int e = 0; e < edits; ++e) {
      const size_t at = rng() % (f.size() - 1);
      switch (rng() % 4) {
        case 0:
          f[at] ^= uint8_t(1u << (rng() % 8));
          break;
        case 1:
          f[at] = uint8_t(rng());
          break;
        case 2:
          f.insert(f.begin() + long(at), uint8_t(rng()));
          break;
        default:
          f.erase(f.begin() + long(at));
          break;
      }
    }
    if (f == clean) continue;
    ++corrupted;
    f.push_back(0x00);  // a delimiter, so the next trial starts clean
    for (const Seen& got : feed_all(&dec, f)) {
      ++accepted;
      EXPECT_EQ(got, truth) << "trial " << trial;
    }
  }
  EXPECT_GT(corrupted, 19000u);
  // A corrupted frame may survive only if the corruption left it intact
  // (e.g. only hit bytes after its delimiter).
  EXPECT_LE(accepted, corrupted / 10);
  EXPECT_EQ(dec.stats().frames_ok, accepted);
  EXPECT_GT(dec.stats().dropped_for(DropReason::kBadCrc), corrupted / 4);
  // Every corrupted frame shows up as at least one drop (or was left intact).
  EXPECT_GE(dec.stats().dropped_total() + accepted, corrupted);
}

TEST(DropReason, Names) {
  EXPECT_STREQ(drop_reason_name(DropReason::kBadCrc), "bad_crc");
  EXPECT_STREQ(drop_reason_name(DropReason::kBadCobs), "bad_cobs");
  EXPECT_STREQ(drop_reason_name(DropReason::kCount), "?");
}

}  // namespace
}  // namespace nmpcm::protocol
