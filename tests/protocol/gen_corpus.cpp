// Writes the decoder fuzzer's seed corpus: a few encoded frames of every
// message type, a 10-frame stream, frames of each malformed class, garbage.
// Usage: gen_corpus OUT_DIR   (the committed corpus is tests/protocol/corpus/)
#include <cstdio>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "nmpcm/protocol/codec.hpp"
#include "protocol_test_util.hpp"

using namespace nmpcm::protocol;
using Bytes = std::vector<uint8_t>;

namespace {

void write(const std::string& dir, const std::string& name, const Bytes& b) {
  std::ofstream(dir + "/" + name, std::ios::binary)
      .write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s OUT_DIR\n", argv[0]);
    return 2;
  }
  const std::string dir = argv[1];
  std::mt19937_64 rng(20261213);
  Bytes stream;
  uint16_t seq = 0;
  for_each_message_type([&](auto proto) {
    using Msg = decltype(proto);
    // A zero message, and two with random contents.
    write(dir, std::string(Msg::kName) + "-zero", test::encode(Msg{}, seq++));
    for (int k = 0; k < 2; ++k) {
      Msg m;
      test::randomise(&m, rng);
      const Bytes f = test::encode(m, seq++);
      write(dir, std::string(Msg::kName) + "-rand" + std::to_string(k), f);
      stream.insert(stream.end(), f.begin(), f.end());
    }
  });
  write(dir, "stream-all-types", stream);
  // Malformed: flipped CRC bit, wrong version, unknown type, truncated.
  Ping p;
  p.ping_id = 0x11223344u;
  p.host_tx_us = 0x1122334455667788ull;
  Bytes bad = test::encode(p, 7);
  bad[7] ^= 0x01;
  write(dir, "bad-crc", bad);
  Bytes trunc = test::encode(p, 7);
  trunc.erase(trunc.begin() + 5, trunc.begin() + 9);
  write(dir, "truncated", trunc);
  Bytes garbage(200);
  for (auto& b : garbage) b = static_cast<uint8_t>(rng());
  Bytes mixed = garbage;
  const Bytes ok = test::encode(p, 8);
  mixed.push_back(0);
  mixed.insert(mixed.end(), ok.begin(), ok.end());
  write(dir, "garbage", garbage);
  write(dir, "garbage-then-frame", mixed);
  const Bytes pay(12, 0x42);
  write(dir, "version-mismatch", test::hand_frame(kProtocolVersion + 1, 9, 1, 12, pay));
  write(dir, "unknown-type", test::hand_frame(kProtocolVersion, 77, 1, 12, pay));
  write(dir, "bad-length-field", test::hand_frame(kProtocolVersion, 9, 1, 11, pay));
  write(dir, "bad-length-type", test::hand_frame(kProtocolVersion, 9, 1, 11, Bytes(11, 0x42)));
  write(dir, "overflow", Bytes(kMaxFrameBytes + 3, 0x5A));
  std::printf("corpus written to %s\n", dir.c_str());
  return 0;
}
