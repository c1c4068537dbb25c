// libFuzzer target on the protocol Decoder: hostile bytes in arbitrary
// chunks. Built by clang++ with -fsanitize=fuzzer,address,undefined, so any
// out-of-bounds access or UB is a crash; the checks below turn logic errors
// (an accepted frame that does not re-encode to itself, inconsistent counters)
// into crashes too.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>

#include "nmpcm/protocol/codec.hpp"

namespace {

using namespace nmpcm::protocol;

void check(bool ok) {
  if (!ok) __builtin_trap();
}

// An accepted frame decodes into its struct, and that struct re-encodes to
// the same payload bytes (the codec is a bijection on valid payloads).
void check_frame(const FrameView& f) {
  check(f.version == kProtocolVersion);
  check(f.payload_len == payload_size(f.type));
  const bool ok = dispatch(f, [&](const auto& msg) {
    uint8_t again[kMaxPayloadBytes];
    uint8_t* end = detail::encode_fields(msg, again);
    check(static_cast<size_t>(end - again) == f.payload_len);
    check(std::memcmp(again, f.payload, f.payload_len) == 0);
    // And a whole frame of it decodes back to the same.
    uint8_t frame[kMaxFrameBytes];
    const size_t n = encode_frame(msg, f.seq, frame, sizeof(frame));
    check(n > 0 && n <= kMaxFrameBytes);
    Decoder inner;
    int seen = 0;
    inner.feed(frame, n, [&](const FrameView& g) {
      ++seen;
      check(g.type == f.type && g.seq == f.seq && g.payload_len == f.payload_len);
      check(std::memcmp(g.payload, f.payload, f.payload_len) == 0);
    });
    check(seen == 1);
  });
  check(ok);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // The first byte picks the chunk size, so chunking is fuzzed too.
  size_t chunk = size > 0 ? (data[0] % 64u) + 1u : 1u;
  static Decoder dec;  // kept across inputs: state carried over must stay safe
  Decoder fresh;
  uint32_t frames = 0;
  for (size_t i = 0; i < size; i += chunk) {
    const size_t n = (size - i < chunk) ? size - i : chunk;
    fresh.feed(data + i, n, [&](const FrameView& f) {
      ++frames;
      check_frame(f);
    });
    dec.feed(data + i, n, [&](const FrameView& f) { check_frame(f); });
  }
  // Counters reconcile: every byte counted; at most one outcome per delimiter
  // (plus one overflow per run of kMaxFrameBytes bytes).
  const DecoderStats& s = fresh.stats();
  check(s.bytes == size);
  check(s.frames_ok == frames);
  size_t delimiters = 0;
  for (size_t i = 0; i < size; ++i) delimiters += (data[i] == 0);
  check(s.frames_ok + s.dropped_total() - s.dropped_for(DropReason::kOverflow) + s.empty_frames <=
        delimiters);
  check(s.dropped_for(DropReason::kOverflow) <= size / (kMaxFrameBytes - 1) + 1);
  // Whole-buffer COBS decode must stay in bounds too.
  uint8_t out[512];
  size_t out_len = 0;
  const size_t n = size < sizeof(out) ? size : sizeof(out);
  if (cobs_decode(data, n, out, sizeof(out), &out_len) == CobsStatus::kOk) {
    check(out_len <= n);
  }
  return 0;
}
