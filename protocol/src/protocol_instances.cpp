// Instantiates the encoder and decoder of every message with the strict MCU
// flags, so the header-only codec is compiled (and, in the Cortex-M7
// configuration, sized by arm-none-eabi-size) even before the firmware uses it.
#include "nmpcm/protocol/codec.hpp"

namespace nmpcm::protocol {

// Encodes one frame of every message type; returns the total bytes.
size_t instantiate_encoders(uint8_t* out, size_t capacity) {
  size_t total = 0;
  uint16_t seq = 0;
  for_each_message_type([&](const auto& msg) {
    const size_t n = encode_frame(msg, seq++, out, capacity);
    total += n;
  });
  return total;
}

// Feeds bytes to a decoder and decodes every accepted frame into its struct;
// returns the number of frames decoded.
uint32_t instantiate_decoder(Decoder* decoder, const uint8_t* data, size_t n) {
  uint32_t decoded = 0;
  decoder->feed(data, n, [&](const FrameView& f) {
    if (dispatch(f, [&](const auto&) { ++decoded; })) {
      return;
    }
  });
  return decoded;
}

}  // namespace nmpcm::protocol
