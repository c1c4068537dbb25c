// Unit tests of the wire codec: CRC-32C, COBS, field encoding, schema hash,
// frame encode/decode of every message.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <map>
#include <random>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "nmpcm/protocol/codec.hpp"
#include "protocol_test_util.hpp"

namespace nmpcm::protocol {
namespace {

using Bytes = std::vector<uint8_t>;

Bytes bytes_of(const std::string& s) {
  return Bytes(s.begin(), s.end());
}

// ---- CRC-32C ----------------------------------------------------------------
// Expected values computed independently (a bitwise Python implementation of
// CRC-32C, reflected poly 0x82F63B78, init/xorout 0xFFFFFFFF); the 32-byte
// vectors are also those of RFC 3720 (iSCSI) appendix B.4.

TEST(Crc32c, StandardCheckValue) {
  const Bytes d = bytes_of("123456789");
  EXPECT_EQ(crc32c(d.data(), d.size()), 0xE3069283u);
}

TEST(Crc32c, Rfc3720Vectors) {
  Bytes zeros(32, 0x00), ones(32, 0xFF), inc(32), dec(32);
  for (int i = 0; i < 32; ++i) {
    inc[i] = static_cast<uint8_t>(i);
    dec[i] = static_cast<uint8_t>(31 - i);
  }
  EXPECT_EQ(crc32c(zeros.data(), zeros.size()), 0x8A9136AAu);
  EXPECT_EQ(crc32c(ones.data(), ones.size()), 0x62A8AB43u);
  EXPECT_EQ(crc32c(inc.data(), inc.size()), 0x46DD794Eu);
  EXPECT_EQ(crc32c(dec.data(), dec.size()), 0x113FDB5Cu);
}

TEST(Crc32c, MoreVectorsAndChaining) {
  EXPECT_EQ(crc32c(nullptr, 0), 0x00000000u);
  const Bytes a = bytes_of("a");
  EXPECT_EQ(crc32c(a.data(), a.size()), 0xC1D04330u);
  const Bytes fox = bytes_of("The quick brown fox jumps over the lazy dog");
  EXPECT_EQ(crc32c(fox.data(), fox.size()), 0x22620404u);
  // Chained over two pieces equals one pass.
  const uint32_t part = crc32c(fox.data(), 10);
  EXPECT_EQ(crc32c(fox.data() + 10, fox.size() - 10, part), 0x22620404u);
}

TEST(Crc32c, UsableAtCompileTime) {
  constexpr uint8_t kCheck[] = {'1', '2', '3', '4', '5', '6', '7', '8', '9'};
  static_assert(crc32c(kCheck, sizeof(kCheck)) == 0xE3069283u, "CRC-32C check value");
  SUCCEED();
}

// ---- COBS ---------------------------------------------------------------------

Bytes cobs_enc(const Bytes& in) {
  Bytes out(cobs_max_encoded_size(in.size()));
  const size_t n = cobs_encode(in.data(), in.size(), out.data(), out.size());
  EXPECT_GT(n, 0u);
  out.resize(n);
  return out;
}

Bytes cobs_dec(const Bytes& in, CobsStatus expect = CobsStatus::kOk) {
  Bytes out(in.size() + 1);
  size_t n = 0;
  EXPECT_EQ(cobs_decode(in.data(), in.size(), out.data(), out.size(), &n), expect);
  out.resize(n);
  return out;
}

Bytes run_of_nonzero(size_t n) {
  Bytes v(n);
  for (size_t i = 0; i < n; ++i) v[i] = static_cast<uint8_t>(1 + i % 255);
  return v;
}

TEST(Cobs, EmptyInput) {
  EXPECT_EQ(cobs_enc({}), Bytes({0x01}));
  EXPECT_EQ(cobs_dec({0x01}), Bytes());
}

TEST(Cobs, ZerosOnly) {
  EXPECT_EQ(cobs_enc({0x00}), Bytes({0x01, 0x01}));
  EXPECT_EQ(cobs_enc({0x00, 0x00}), Bytes({0x01, 0x01, 0x01}));
  const Bytes zeros(300, 0x00);
  const Bytes enc = cobs_enc(zeros);
  EXPECT_EQ(enc, Bytes(301, 0x01));
  EXPECT_EQ(cobs_dec(enc), zeros);
}

TEST(Cobs, CanonicalExamples) {
  // The examples of the COBS paper / common references.
  EXPECT_EQ(cobs_enc({0x11, 0x22, 0x00, 0x33}), Bytes({0x03, 0x11, 0x22, 0x02, 0x33}));
  EXPECT_EQ(cobs_enc({0x11, 0x00, 0x00, 0x00}), Bytes({0x02, 0x11, 0x01, 0x01, 0x01}));
}

// Runs of 253/254/255 non-zero bytes straddle the 254-byte block limit.
TEST(Cobs, LongRunsAroundBlockLimit) {
  for (size_t n : {252u, 253u, 254u, 255u, 256u, 508u, 509u}) {
    const Bytes in = run_of_nonzero(n);
    const Bytes enc = cobs_enc(in);
    for (uint8_t b : enc) ASSERT_NE(b, 0x00) << n;
    EXPECT_LE(enc.size(), cobs_max_encoded_size(n)) << n;
    // Independently: one code byte per started 254-byte block.
    EXPECT_EQ(enc.size(), n + (n + 253) / 254) << n;
    EXPECT_EQ(cobs_dec(enc), in) << n;
  }
  // 254 non-zero: one full block, code 0xFF, no trailing code byte.
  const Bytes enc254 = cobs_enc(run_of_nonzero(254));
  EXPECT_EQ(enc254.front(), 0xFF);
  EXPECT_EQ(enc254.size(), 255u);
  // 255 non-zero: a full block then a block of one byte.
  const Bytes enc255 = cobs_enc(run_of_nonzero(255));
  EXPECT_EQ(enc255[0], 0xFF);
  EXPECT_EQ(enc255[255], 0x02);
  // Zero after 254 non-zero bytes.
  Bytes in = run_of_nonzero(254);
  in.push_back(0x00);
  EXPECT_EQ(cobs_dec(cobs_enc(in)), in);
}

TEST(Cobs, EncodeRefusesSmallOutput) {
  const Bytes in = run_of_nonzero(300);
  const size_t need = cobs_enc(in).size();
  Bytes out(need + 8, 0xAA);
  EXPECT_EQ(cobs_encode(in.data(), in.size(), out.data(), need - 1), 0u);
  // Nothing written past the capacity given.
  for (size_t i = need - 1; i < out.size(); ++i) EXPECT_EQ(out[i], 0xAA);
  EXPECT_EQ(cobs_encode(in.data(), in.size(), out.data(), need), need);
}

TEST(Cobs, DecodeRejectsMalformed) {
  cobs_dec({0x05, 0x11, 0x22}, CobsStatus::kTruncated);
  cobs_dec({0x02, 0x00}, CobsStatus::kZeroByte);
  cobs_dec({0x00}, CobsStatus::kZeroByte);
  Bytes out(2);
  size_t n = 0;
  const Bytes in = {0x04, 0x11, 0x22, 0x33};
  EXPECT_EQ(cobs_decode(in.data(), in.size(), out.data(), out.size(), &n),
            CobsStatus::kOutputTooSmall);
}

TEST(Cobs, RandomRoundTrip) {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 500; ++trial) {
    Bytes in(rng() % 700);
    const int zero_pct = static_cast<int>(rng() % 100);
    for (auto& b : in)
      b = (static_cast<int>(rng() % 100) < zero_pct) ? 0 : uint8_t(1 + rng() % 255);
    const Bytes enc = cobs_enc(in);
    for (uint8_t b : enc) ASSERT_NE(b, 0);
    ASSERT_EQ(cobs_dec(enc), in);
  }
}

// ---- Field encoding -------------------------------------------------------------

// The layout of Ping written out by hand: u32 then u64, little-endian.
TEST(FieldEncoding, PingLayoutByHand) {
  Ping m;
  m.ping_id = 0x04030201u;
  m.host_tx_us = 0x1817161514131211ull;
  const Bytes frame = test::encode(m, 0xBEEF);
  ASSERT_EQ(frame.back(), 0x00);
  const Bytes raw = cobs_dec(Bytes(frame.begin(), frame.end() - 1));
  const Bytes expect_head = {kProtocolVersion,
                             9,
                             0xEF,
                             0xBE,
                             12,
                             0,
                             0x01,
                             0x02,
                             0x03,
                             0x04,
                             0x11,
                             0x12,
                             0x13,
                             0x14,
                             0x15,
                             0x16,
                             0x17,
                             0x18};
  ASSERT_EQ(raw.size(), expect_head.size() + 4);
  EXPECT_EQ(Bytes(raw.begin(), raw.begin() + 18), expect_head);
  const uint32_t crc = crc32c(raw.data(), 18);
  EXPECT_EQ(raw[18], crc & 0xFF);
  EXPECT_EQ(raw[19], (crc >> 8) & 0xFF);
  EXPECT_EQ(raw[20], (crc >> 16) & 0xFF);
  EXPECT_EQ(raw[21], crc >> 24);
}

TEST(FieldEncoding, FloatsBitExactIncludingNanPayloads) {
  MotorCommand m;
  const uint32_t patterns[] = {0x7FC00001u,
                               0xFFBADBEEu,
                               0x7F800001u /* signalling NaN */,
                               0x80000000u /* -0 */,
                               0x00000001u /* denormal */,
                               0x7F800000u};
  for (size_t i = 0; i < 4; ++i) std::memcpy(&m.rotor_radps[i], &patterns[i], 4);
  std::memcpy(&m.u[0], &patterns[4], 4);
  std::memcpy(&m.u[1], &patterns[5], 4);
  MotorCommand back;
  ASSERT_TRUE(test::round_trip(m, &back));
  for (size_t i = 0; i < 4; ++i) {
    uint32_t bits;
    std::memcpy(&bits, &back.rotor_radps[i], 4);
    EXPECT_EQ(bits, patterns[i]) << i;
  }
  uint32_t b4, b5;
  std::memcpy(&b4, &back.u[0], 4);
  std::memcpy(&b5, &back.u[1], 4);
  EXPECT_EQ(b4, patterns[4]);
  EXPECT_EQ(b5, patterns[5]);
}

// Every message with random field values (random bit patterns, so NaNs and
// extremes included) survives encode -> decode bit-exactly.
TEST(FrameRoundTrip, EveryMessageRandomised) {
  std::mt19937_64 rng(12345);
  int types = 0;
  for_each_message_type([&](auto proto) {
    using Msg = decltype(proto);
    ++types;
    for (int trial = 0; trial < 200; ++trial) {
      Msg m;
      test::randomise(&m, rng);
      const uint16_t seq = static_cast<uint16_t>(rng());
      const Bytes frame = test::encode(m, seq);
      ASSERT_LE(frame.size(), max_frame_size<Msg>());
      ASSERT_LE(frame.size(), kMaxFrameBytes);
      for (size_t i = 0; i + 1 < frame.size(); ++i) ASSERT_NE(frame[i], 0x00);
      Decoder dec;
      int got = 0;
      dec.feed(frame.data(), frame.size(), [&](const FrameView& f) {
        ++got;
        EXPECT_EQ(f.type, Msg::kType);
        EXPECT_EQ(f.seq, seq);
        EXPECT_EQ(f.version, kProtocolVersion);
        EXPECT_EQ(f.payload_len, payload_size<Msg>());
        Msg back;
        ASSERT_TRUE(decode_payload(f, &back));
        EXPECT_EQ(test::field_bytes(back), test::field_bytes(m)) << Msg::kName;
      });
      ASSERT_EQ(got, 1) << Msg::kName;
      EXPECT_EQ(dec.stats().frames_ok, 1u);
      EXPECT_EQ(dec.stats().dropped_total(), 0u);
    }
  });
  EXPECT_EQ(types, static_cast<int>(kMessageCount));
}

TEST(FrameRoundTrip, DispatchPicksTheRightStruct) {
  Config c;
  c.config_id = 77;
  c.stage_weights[15] = 3.5f;
  const Bytes frame = test::encode(c, 1);
  Decoder dec;
  int seen = 0;
  dec.feed(frame.data(), frame.size(), [&](const FrameView& f) {
    EXPECT_TRUE(dispatch(f, [&](const auto& m) {
      using M = std::decay_t<decltype(m)>;
      if constexpr (std::is_same_v<M, Config>) {
        EXPECT_EQ(m.config_id, 77u);
        EXPECT_EQ(m.stage_weights[15], 3.5f);
        ++seen;
      } else {
        ADD_FAILURE() << "dispatched to " << M::kName;
      }
    }));
    Ping wrong;
    EXPECT_FALSE(decode_payload(f, &wrong));
  });
  EXPECT_EQ(seen, 1);
}

TEST(FrameEncoding, CapacityTooSmallReturnsZeroAndStaysInBounds) {
  SensorFrame s;
  std::mt19937_64 rng(3);
  test::randomise(&s, rng);
  const Bytes frame = test::encode(s, 9);
  Bytes out(frame.size() + 16, 0x5A);
  EXPECT_EQ(encode_frame(s, 9, out.data(), frame.size() - 1), 0u);
  for (size_t i = frame.size() - 1; i < out.size(); ++i) EXPECT_EQ(out[i], 0x5A);
  EXPECT_EQ(encode_frame(s, 9, out.data(), 0), 0u);
  EXPECT_EQ(encode_frame(s, 9, out.data(), frame.size()), frame.size());
  EXPECT_TRUE(std::equal(frame.begin(), frame.end(), out.begin()));
}

// ---- Sizes and schema, checked against messages.def parsed independently ------

struct DefField {
  std::string msg, ctype, name;
  size_t count;
};

struct ParsedDef {
  std::vector<std::pair<std::string, int>> messages;
  std::vector<DefField> fields;
};

ParsedDef parse_def() {
  std::ifstream in(NMPCM_MESSAGES_DEF_PATH);
  EXPECT_TRUE(in.good()) << NMPCM_MESSAGES_DEF_PATH;
  ParsedDef d;
  const std::regex msg_re(R"(^NMPCM_MESSAGE\((\w+),\s*(\d+)\))");
  const std::regex field_re(R"(^NMPCM_FIELD\((\w+),\s*(\w+),\s*(\w+)\))");
  const std::regex array_re(R"(^NMPCM_ARRAY\((\w+),\s*(\w+),\s*(\w+),\s*(\d+)\))");
  std::string line;
  std::smatch m;
  while (std::getline(in, line)) {
    if (std::regex_search(line, m, msg_re)) {
      d.messages.emplace_back(m[1], std::stoi(m[2]));
    } else if (std::regex_search(line, m, field_re)) {
      d.fields.push_back({m[1], m[2], m[3], 1});
    } else if (std::regex_search(line, m, array_re)) {
      d.fields.push_back({m[1], m[2], m[3], std::stoul(m[4])});
    }
  }
  return d;
}

TEST(Schema, PayloadSizesMatchTheDefinitionFile) {
  const std::map<std::string, size_t> type_bytes = {
      {"uint8_t", 1},  {"int8_t", 1},   {"char", 1},    {"uint16_t", 2},
      {"int16_t", 2},  {"uint32_t", 4}, {"int32_t", 4}, {"float", 4},
      {"uint64_t", 8}, {"int64_t", 8},  {"double", 8}};
  const ParsedDef d = parse_def();
  ASSERT_EQ(d.messages.size(), kMessageCount);
  size_t max_payload = 0;
  for (const auto& [name, id] : d.messages) {
    size_t bytes = 0;
    for (const auto& f : d.fields) {
      if (f.msg != name) continue;
      ASSERT_TRUE(type_bytes.count(f.ctype)) << f.ctype;
      bytes += type_bytes.at(f.ctype) * f.count;
    }
    EXPECT_EQ(payload_size(static_cast<MsgType>(id)), bytes) << name;
    EXPECT_STREQ(msg_name(static_cast<MsgType>(id)), name.c_str());
    max_payload = std::max(max_payload, bytes);
  }
  EXPECT_EQ(kMaxPayloadBytes, max_payload);
  EXPECT_EQ(kMaxFrameBytes, cobs_max_encoded_size(max_payload + 10) + 1);
}

TEST(Schema, HashCoversEveryFieldOfTheDefinitionFile) {
  // Rebuild the canonical text from the file and compare.
  const ParsedDef d = parse_def();
  std::string text;
  for (const auto& [name, id] : d.messages) {
    text += name + ":" + std::to_string(id) + "{";
    for (const auto& f : d.fields) {
      if (f.msg != name) continue;
      text += f.ctype + " " + f.name;
      if (f.count != 1) text += "[" + std::to_string(f.count) + "]";
      text += ";";
    }
    text += "}";
  }
  // A 1-element NMPCM_ARRAY would also print [1]; messages.def has none.
  EXPECT_EQ(std::string(kSchemaText), text);
  EXPECT_EQ(kSchemaHash, fnv1a32(text.data(), text.size()));
}

TEST(Schema, Fnv1aVectors) {
  // Published FNV-1a 32-bit test vectors.
  EXPECT_EQ(fnv1a32("", 0), 0x811C9DC5u);
  EXPECT_EQ(fnv1a32("a", 1), 0xE40C292Cu);
  EXPECT_EQ(fnv1a32("foobar", 6), 0xBF9CF968u);
}

TEST(Schema, HashChangesWhenTheDefinitionChanges) {
  const std::string base(kSchemaText);
  auto hash = [](const std::string& s) { return fnv1a32(s.data(), s.size()); };
  ASSERT_EQ(hash(base), kSchemaHash);
  auto replaced = [&](const std::string& from, const std::string& to) {
    std::string s = base;
    const size_t at = s.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    s.replace(at, from.size(), to);
    return s;
  };
  // A type change, a rename, a count change, an id change, a reorder.
  EXPECT_NE(hash(replaced("float ts_s;", "double ts_s;")), kSchemaHash);
  EXPECT_NE(hash(replaced("uint32_t ping_id;", "uint32_t ping_nr;")), kSchemaHash);
  EXPECT_NE(hash(replaced("char text[64];", "char text[63];")), kSchemaHash);
  EXPECT_NE(hash(replaced("Ping:9{", "Ping:11{")), kSchemaHash);
  EXPECT_NE(hash(replaced("uint32_t ping_id;uint64_t host_tx_us;",
                          "uint64_t host_tx_us;uint32_t ping_id;")),
            kSchemaHash);
  // And is a compile-time constant.
  static_assert(kSchemaHash == fnv1a32(kSchemaText, sizeof(kSchemaText) - 1), "constexpr");
}

// ---- finite_all -----------------------------------------------------------------

TEST(FiniteAll, DetectsNanAndInf) {
  float v[4] = {0.f, -1.f, 3.4e38f, 1e-45f};
  EXPECT_TRUE(finite_all(v, 4));
  v[2] = std::numeric_limits<float>::infinity();
  EXPECT_FALSE(finite_all(v, 4));
  EXPECT_TRUE(finite_all(v, 2));
  v[2] = -std::numeric_limits<float>::infinity();
  EXPECT_FALSE(finite_all(v, 4));
  v[2] = std::nanf("");
  EXPECT_FALSE(finite_all(v, 4));
  EXPECT_TRUE(finite_all(v, 0));
}

}  // namespace
}  // namespace nmpcm::protocol
