// Helpers shared by the protocol tests and the corpus generator.
#pragma once

#include <cstring>
#include <random>
#include <vector>

#include "nmpcm/protocol/codec.hpp"

namespace nmpcm::protocol::test {

// One encoded frame of m (with its 0x00 delimiter).
template <class Msg>
std::vector<uint8_t> encode(const Msg& m, uint16_t seq) {
  std::vector<uint8_t> out(max_frame_size<Msg>());
  const size_t n = encode_frame(m, seq, out.data(), out.size());
  out.resize(n);
  return out;
}

// Every field element's bytes in wire order, host byte order (a struct
// comparison that ignores padding and compares floats bit-exactly).
template <class Msg>
std::vector<uint8_t> field_bytes(const Msg& m) {
  std::vector<uint8_t> v;
  for_each_field(m, [&](const char*, const auto* first, size_t count) {
    const auto* p = reinterpret_cast<const uint8_t*>(first);
    v.insert(v.end(), p, p + sizeof(*first) * count);
  });
  return v;
}

// Random bit patterns in every field (NaNs, infinities, extremes included).
template <class Msg, class Rng>
void randomise(Msg* m, Rng& rng) {
  for_each_field(*m, [&](const char*, auto* first, size_t count) {
    for (size_t i = 0; i < count; ++i) {
      const uint64_t bits = rng();
      std::memcpy(&first[i], &bits, sizeof(first[i]));
    }
  });
}

// Encodes m, decodes it with a fresh Decoder into *back; true if exactly one
// frame of the right type came out.
template <class Msg>
bool round_trip(const Msg& m, Msg* back) {
  const std::vector<uint8_t> frame = encode(m, 1);
  Decoder dec;
  int got = 0;
  dec.feed(frame.data(), frame.size(), [&](const FrameView& f) {
    if (decode_payload(f, back)) ++got;
  });
  return got == 1;
}

// A frame built by hand (not by encode_frame), so any header field can be
// made wrong while the CRC stays valid. crc_delta != 0 corrupts the CRC.
inline std::vector<uint8_t> hand_frame(uint8_t version, uint8_t type, uint16_t seq,
                                       uint16_t len_field, const std::vector<uint8_t>& payload,
                                       uint32_t crc_delta = 0) {
  std::vector<uint8_t> raw = {version,
                              type,
                              static_cast<uint8_t>(seq & 0xFF),
                              static_cast<uint8_t>(seq >> 8),
                              static_cast<uint8_t>(len_field & 0xFF),
                              static_cast<uint8_t>(len_field >> 8)};
  raw.insert(raw.end(), payload.begin(), payload.end());
  const uint32_t crc = crc32c(raw.data(), raw.size()) ^ crc_delta;
  for (int i = 0; i < 4; ++i) raw.push_back(static_cast<uint8_t>(crc >> (8 * i)));
  std::vector<uint8_t> out(cobs_max_encoded_size(raw.size()));
  out.resize(cobs_encode(raw.data(), raw.size(), out.data(), out.size()));
  out.push_back(0x00);
  return out;
}

}  // namespace nmpcm::protocol::test
