// Shared helpers for the end-to-end link tests: send one encoded message, and wait for a
// message of one type (other frames are skipped).
#pragma once

#include <gtest/gtest.h>

#include <chrono>
#include <cstdint>
#include <optional>

#include "nmpcm/link/transport.hpp"
#include "nmpcm/protocol/codec.hpp"

namespace nmpcm::link::testing {

template <class Msg>
void send(Transport& t, const Msg& m, uint16_t seq) {
  uint8_t buf[protocol::kMaxFrameBytes];
  const size_t n = protocol::encode_frame(m, seq, buf, sizeof buf);
  ASSERT_GT(n, 0u);
  t.write(buf, n);
}

// Reads until a Msg arrives (other frames are skipped) or timeout.
template <class Msg>
std::optional<Msg> await(Transport& t, protocol::Decoder& dec, std::chrono::milliseconds timeout) {
  std::optional<Msg> got;
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (!got && std::chrono::steady_clock::now() < deadline) {
    uint8_t buf[256];
    const size_t n = t.read(buf, sizeof buf, std::chrono::milliseconds(20));
    dec.feed(buf, n, [&](const protocol::FrameView& f) {
      Msg m;
      if (!got && protocol::decode_payload(f, &m)) got = m;
    });
  }
  return got;
}

}  // namespace nmpcm::link::testing
