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

}  // namespace nmpcm::protocol::test
