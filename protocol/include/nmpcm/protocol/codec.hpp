// Wire codec of the NMPCM-HIL link: field-by-field little-endian payloads,
// a 6-byte header, CRC-32C and COBS framing with a 0x00 delimiter.
//
//   frame on the wire = COBS(header | payload | crc32c) 0x00
//   header            = u8 protocol_version, u8 msg_type, u16 seq, u16 payload_len
//   crc32c            = CRC-32C (Castagnoli) over header + payload, little-endian
//
// Usable on the MCU: header-only, no heap, no exceptions, no RTTI, every size
// fixed at compile time. The decoder only writes into its own fixed buffer and
// treats every byte it is fed as hostile.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <type_traits>

#include "nmpcm/protocol/messages.hpp"

namespace nmpcm::protocol {

// ---- Schema hash -----------------------------------------------------------

// The message definitions as one canonical text:
// "Name:id{ctype field;ctype field[count];}..." for every message in order.
// Any change of a name, type, count, id or order changes this text and so
// kSchemaHash (the analogue of MAVLink's CRC_EXTRA, over the whole schema).
inline constexpr char kSchemaText[] =
#define NMPCM_MESSAGE(Name, id) #Name ":" #id "{"
#define NMPCM_FIELD(Name, ctype, field) #ctype " " #field ";"
#define NMPCM_ARRAY(Name, ctype, field, count) #ctype " " #field "[" #count "];"
#define NMPCM_MESSAGE_END(Name) "}"
#include "nmpcm/protocol/messages.def"
#undef NMPCM_MESSAGE
#undef NMPCM_FIELD
#undef NMPCM_ARRAY
#undef NMPCM_MESSAGE_END
    "";

// 32-bit FNV-1a of text[0..n) (the hash function of kSchemaHash).
constexpr uint32_t fnv1a32(const char* text, size_t n) {
  uint32_t h = 2166136261u;
  for (size_t i = 0; i < n; ++i) {
    h ^= static_cast<uint8_t>(text[i]);
    h *= 16777619u;
  }
  return h;
}

// Hash of the message definitions, exchanged in Hello/HelloAck.
inline constexpr uint32_t kSchemaHash = fnv1a32(kSchemaText, sizeof(kSchemaText) - 1);

// ---- CRC-32C ---------------------------------------------------------------

namespace detail {
// 256-entry table of the reflected Castagnoli polynomial 0x82F63B78 (1 kB of flash).
struct Crc32cTable {
  uint32_t entry[256];
};
constexpr Crc32cTable make_crc32c_table() {
  Crc32cTable t{};
  for (uint32_t i = 0; i < 256u; ++i) {
    uint32_t c = i;
    for (int k = 0; k < 8; ++k) {
      c = (c & 1u) ? (c >> 1) ^ 0x82F63B78u : (c >> 1);
    }
    t.entry[i] = c;
  }
  return t;
}
inline constexpr Crc32cTable kCrc32cTable = make_crc32c_table();
}  // namespace detail

// Continues a CRC-32C over data[0..n). Start with crc = 0; the init and final
// xor (0xFFFFFFFF) are applied inside, so calls chain: crc32c(b, crc32c(a)).
constexpr uint32_t crc32c(const uint8_t* data, size_t n, uint32_t crc = 0) {
  uint32_t c = ~crc;
  for (size_t i = 0; i < n; ++i) {
    c = detail::kCrc32cTable.entry[(c ^ data[i]) & 0xFFu] ^ (c >> 8);
  }
  return ~c;
}

// ---- Little-endian field primitives -----------------------------------------

namespace detail {

// Bytes of one scalar on the wire (equal to its size: no padding, no packing).
template <class T>
constexpr size_t wire_size() {
  static_assert(std::is_arithmetic_v<T>, "messages.def fields must be arithmetic scalars");
  return sizeof(T);
}

template <class U>
inline uint8_t* put_uint(uint8_t* p, U v) {
  for (size_t i = 0; i < sizeof(U); ++i) {
    p[i] = static_cast<uint8_t>(v >> (8u * i));
  }
  return p + sizeof(U);
}

template <class U>
inline const uint8_t* get_uint(const uint8_t* p, U* v) {
  U r = 0;
  for (size_t i = 0; i < sizeof(U); ++i) {
    r = static_cast<U>(r | static_cast<U>(static_cast<U>(p[i]) << (8u * i)));
  }
  *v = r;
  return p + sizeof(U);
}

// Unsigned integer of the same width as T (floats: their bit pattern).
template <size_t kBytes>
struct UintOfSize;
template <>
struct UintOfSize<1> {
  using type = uint8_t;
};
template <>
struct UintOfSize<2> {
  using type = uint16_t;
};
template <>
struct UintOfSize<4> {
  using type = uint32_t;
};
template <>
struct UintOfSize<8> {
  using type = uint64_t;
};

// Writes one scalar little-endian. Floats go as their IEEE-754 bits (a scalar
// copy, so NaN payloads survive bit-exactly); signed integers as two's complement.
template <class T>
inline uint8_t* put(uint8_t* p, const T& v) {
  using U = typename UintOfSize<sizeof(T)>::type;
  U bits;
  std::memcpy(&bits, &v, sizeof(T));
  return put_uint<U>(p, bits);
}

// Reads one scalar written by put().
template <class T>
inline const uint8_t* get(const uint8_t* p, T* v) {
  using U = typename UintOfSize<sizeof(T)>::type;
  U bits;
  p = get_uint<U>(p, &bits);
  std::memcpy(v, &bits, sizeof(T));
  return p;
}

}  // namespace detail

// ---- Per-message sizes, encoders and decoders (generated from messages.def) ----

// Payload size of Msg on the wire [B].
template <class Msg>
constexpr size_t payload_size();

#define NMPCM_MESSAGE(Name, id)           \
  template <>                             \
  constexpr size_t payload_size<Name>() { \
    return 0
#define NMPCM_FIELD(Name, ctype, field) +detail::wire_size<ctype>()
#define NMPCM_ARRAY(Name, ctype, field, count) +detail::wire_size<ctype>() * (count)
#define NMPCM_MESSAGE_END(Name) \
  ;                             \
  }
#include "nmpcm/protocol/messages.def"
#undef NMPCM_MESSAGE
#undef NMPCM_FIELD
#undef NMPCM_ARRAY
#undef NMPCM_MESSAGE_END

namespace detail {

// encode_fields(msg, out): writes payload_size<Msg>() bytes, returns the end.
#define NMPCM_MESSAGE(Name, id) inline uint8_t* encode_fields(const Name& m, uint8_t* p) {
#define NMPCM_FIELD(Name, ctype, field) p = put<ctype>(p, m.field);
#define NMPCM_ARRAY(Name, ctype, field, count) \
  for (size_t i_ = 0; i_ < (count); ++i_) {    \
    p = put<ctype>(p, m.field[i_]);            \
  }
#define NMPCM_MESSAGE_END(Name) \
  return p;                     \
  }
#include "nmpcm/protocol/messages.def"
#undef NMPCM_MESSAGE
#undef NMPCM_FIELD
#undef NMPCM_ARRAY
#undef NMPCM_MESSAGE_END

// decode_fields(in, msg): reads payload_size<Msg>() bytes, returns the end.
#define NMPCM_MESSAGE(Name, id) inline const uint8_t* decode_fields(const uint8_t* p, Name* m) {
#define NMPCM_FIELD(Name, ctype, field) p = get<ctype>(p, &m->field);
#define NMPCM_ARRAY(Name, ctype, field, count) \
  for (size_t i_ = 0; i_ < (count); ++i_) {    \
    p = get<ctype>(p, &m->field[i_]);          \
  }
#define NMPCM_MESSAGE_END(Name) \
  return p;                     \
  }
#include "nmpcm/protocol/messages.def"
#undef NMPCM_MESSAGE
#undef NMPCM_FIELD
#undef NMPCM_ARRAY
#undef NMPCM_MESSAGE_END

constexpr size_t max_of(size_t a, size_t b) {
  return a > b ? a : b;
}

}  // namespace detail

// Calls fn(const char* field_name, T* first_element, size_t count) for every
// field of msg in wire order (scalars have count 1). Works on const and
// mutable messages; used by tests, log writers and pretty-printers.
#define NMPCM_MESSAGE(Name, id) \
  template <class M, class F>   \
  std::enable_if_t<std::is_same_v<std::remove_const_t<M>, Name>> for_each_field(M& m, F&& fn) {
#define NMPCM_FIELD(Name, ctype, field) fn(#field, &m.field, size_t{1});
#define NMPCM_ARRAY(Name, ctype, field, count) fn(#field, &m.field[0], size_t{count});
#define NMPCM_MESSAGE_END(Name) }
#include "nmpcm/protocol/messages.def"
#undef NMPCM_MESSAGE
#undef NMPCM_FIELD
#undef NMPCM_ARRAY
#undef NMPCM_MESSAGE_END

// Calls fn(Msg{}) once for every message type, in messages.def order.
template <class F>
void for_each_message_type(F&& fn) {
#define NMPCM_MESSAGE(Name, id) fn(Name{});
#define NMPCM_FIELD(Name, ctype, field)
#define NMPCM_ARRAY(Name, ctype, field, count)
#define NMPCM_MESSAGE_END(Name)
#include "nmpcm/protocol/messages.def"
#undef NMPCM_MESSAGE
#undef NMPCM_FIELD
#undef NMPCM_ARRAY
#undef NMPCM_MESSAGE_END
}

// Payload size of a message type on the wire [B]; 0 for an unknown type.
constexpr size_t payload_size(MsgType type) {
  switch (type) {
#define NMPCM_MESSAGE(Name, id) \
  case MsgType::k##Name:        \
    return payload_size<Name>();
#define NMPCM_FIELD(Name, ctype, field)
#define NMPCM_ARRAY(Name, ctype, field, count)
#define NMPCM_MESSAGE_END(Name)
#include "nmpcm/protocol/messages.def"
#undef NMPCM_MESSAGE
#undef NMPCM_FIELD
#undef NMPCM_ARRAY
#undef NMPCM_MESSAGE_END
  }
  return 0;
}

// True if raw_type is a message id of messages.def.
constexpr bool is_known_type(uint8_t raw_type) {
  return payload_size(static_cast<MsgType>(raw_type)) != 0;
}

// Name of a message type ("Hello", ...); "?" for an unknown type.
constexpr const char* msg_name(MsgType type) {
  switch (type) {
#define NMPCM_MESSAGE(Name, id) \
  case MsgType::k##Name:        \
    return #Name;
#define NMPCM_FIELD(Name, ctype, field)
#define NMPCM_ARRAY(Name, ctype, field, count)
#define NMPCM_MESSAGE_END(Name)
#include "nmpcm/protocol/messages.def"
#undef NMPCM_MESSAGE
#undef NMPCM_FIELD
#undef NMPCM_ARRAY
#undef NMPCM_MESSAGE_END
  }
  return "?";
}

namespace detail {
// Payload sizes of all messages, in messages.def order.
inline constexpr size_t kPayloadSizes[] = {
#define NMPCM_MESSAGE(Name, id) payload_size<Name>(),
#define NMPCM_FIELD(Name, ctype, field)
#define NMPCM_ARRAY(Name, ctype, field, count)
#define NMPCM_MESSAGE_END(Name)
#include "nmpcm/protocol/messages.def"
#undef NMPCM_MESSAGE
#undef NMPCM_FIELD
#undef NMPCM_ARRAY
#undef NMPCM_MESSAGE_END
};
constexpr size_t max_payload_size() {
  size_t m = 0;
  for (size_t s : kPayloadSizes) {
    m = max_of(m, s);
  }
  return m;
}
}  // namespace detail

// Number of message types in messages.def.
inline constexpr size_t kMessageCount = sizeof(detail::kPayloadSizes) / sizeof(size_t);

// Largest payload of any message [B].
inline constexpr size_t kMaxPayloadBytes = detail::max_payload_size();

// ---- Frame sizes --------------------------------------------------------------

inline constexpr size_t kHeaderBytes = 6;  // version, type, seq (2), payload_len (2)
inline constexpr size_t kCrcBytes = 4;     // CRC-32C, little-endian

// Worst-case COBS output for n input bytes: one code byte per started block of 254.
constexpr size_t cobs_max_encoded_size(size_t n) {
  return n + n / 254u + 1u;
}

// Largest encoded frame of Msg on the wire, including COBS overhead and the 0x00 [B].
template <class Msg>
constexpr size_t max_frame_size() {
  return cobs_max_encoded_size(kHeaderBytes + payload_size<Msg>() + kCrcBytes) + 1u;
}

// Largest unencoded frame (header + payload + CRC) [B].
inline constexpr size_t kMaxRawFrameBytes = kHeaderBytes + kMaxPayloadBytes + kCrcBytes;
// Largest encoded frame of any message, including COBS overhead and the 0x00 [B].
inline constexpr size_t kMaxFrameBytes = cobs_max_encoded_size(kMaxRawFrameBytes) + 1u;

static_assert(kMaxPayloadBytes <= 0xFFFFu, "payload_len is a u16");

// ---- COBS ----------------------------------------------------------------------

// COBS-encodes in[0..n) into out (no delimiter added). Returns the bytes
// written, or 0 if out_capacity is too small. in and out must not overlap.
inline size_t cobs_encode(const uint8_t* in, size_t n, uint8_t* out, size_t out_capacity) {
  if (out_capacity == 0) {
    return 0;
  }
  size_t code_at = 0;  // where the current block's code byte goes
  size_t w = 1;
  uint8_t code = 1;  // 1 + bytes in the current block
  for (size_t i = 0; i < n; ++i) {
    if (in[i] == 0) {
      out[code_at] = code;
      code = 1;
      if (w >= out_capacity) {
        return 0;
      }
      code_at = w++;
    } else {
      if (w >= out_capacity) {
        return 0;
      }
      out[w++] = in[i];
      ++code;
      if (code == 0xFF) {
        // A full block of 254 non-zero bytes carries no implied zero.
        out[code_at] = code;
        code = 1;
        if (w >= out_capacity) {
          return 0;
        }
        code_at = w++;
      }
    }
  }
  out[code_at] = code;
  return w;
}

// Why cobs_decode() refused its input.
enum class CobsStatus : uint8_t {
  kOk,
  kZeroByte,   // a 0x00 inside the encoded data (it is the delimiter)
  kTruncated,  // a code byte points past the end of the data
  kOutputTooSmall,
};

// COBS-decodes in[0..n) (without delimiter) into out. Decoding in place
// (out == in) is allowed: the output never overtakes the input.
inline CobsStatus cobs_decode(const uint8_t* in, size_t n, uint8_t* out, size_t out_capacity,
                              size_t* out_len) {
  size_t r = 0;
  size_t w = 0;
  *out_len = 0;
  while (r < n) {
    const uint8_t code = in[r++];
    if (code == 0) {
      return CobsStatus::kZeroByte;
    }
    const size_t run = static_cast<size_t>(code) - 1u;
    if (run > n - r) {
      return CobsStatus::kTruncated;
    }
    if (run > out_capacity - w) {
      return CobsStatus::kOutputTooSmall;
    }
    for (size_t k = 0; k < run; ++k) {
      const uint8_t b = in[r++];
      if (b == 0) {
        return CobsStatus::kZeroByte;
      }
      out[w++] = b;
    }
    // Every block but a full one (code 0xFF) and the last ends in an implied zero.
    if (code != 0xFF && r < n) {
      if (w >= out_capacity) {
        return CobsStatus::kOutputTooSmall;
      }
      out[w++] = 0;
    }
  }
  *out_len = w;
  return CobsStatus::kOk;
}

// ---- Frames ---------------------------------------------------------------------

// Encodes msg as one frame with sequence number seq into out. Returns the
// bytes written including the trailing 0x00, or 0 if out_capacity is too
// small (max_frame_size<Msg>() is always enough).
template <class Msg>
size_t encode_frame(const Msg& msg, uint16_t seq, uint8_t* out, size_t out_capacity) {
  constexpr size_t kPayload = payload_size<Msg>();
  constexpr size_t kRaw = kHeaderBytes + kPayload + kCrcBytes;
  uint8_t raw[kRaw];
  uint8_t* p = raw;
  p = detail::put<uint8_t>(p, kProtocolVersion);
  p = detail::put<uint8_t>(p, static_cast<uint8_t>(Msg::kType));
  p = detail::put<uint16_t>(p, seq);
  p = detail::put<uint16_t>(p, static_cast<uint16_t>(kPayload));
  p = detail::encode_fields(msg, p);
  const uint32_t crc = crc32c(raw, kHeaderBytes + kPayload);
  p = detail::put<uint32_t>(p, crc);
  if (out_capacity < 1) {
    return 0;
  }
  const size_t n = cobs_encode(raw, kRaw, out, out_capacity - 1u);
  if (n == 0) {
    return 0;
  }
  out[n] = 0x00;
  return n + 1u;
}

// One decoded, CRC-checked frame. payload points into the decoder's buffer:
// valid only during the on_frame call.
struct FrameView {
  uint8_t version;         // protocol version of the sender (== kProtocolVersion)
  MsgType type;            // a known message type
  uint16_t seq;            // the sender's per-direction frame counter
  const uint8_t* payload;  // payload_len bytes
  uint16_t payload_len;    // == payload_size(type)
};

// Decodes the payload of f into *out. False (and *out untouched) if f is not
// a Msg or its length does not match.
template <class Msg>
bool decode_payload(const FrameView& f, Msg* out) {
  if (f.type != Msg::kType || f.payload_len != payload_size<Msg>() || f.payload == nullptr) {
    return false;
  }
  detail::decode_fields(f.payload, out);
  return true;
}

// Decodes f into the struct of its type and calls fn(const Msg&). False if
// the type is unknown or the length does not match.
template <class F>
bool dispatch(const FrameView& f, F&& fn) {
  switch (f.type) {
#define NMPCM_MESSAGE(Name, id)      \
  case MsgType::k##Name: {           \
    Name m{};                        \
    if (!decode_payload(f, &m)) {    \
      return false;                  \
    }                                \
    fn(static_cast<const Name&>(m)); \
    return true;                     \
  }
#define NMPCM_FIELD(Name, ctype, field)
#define NMPCM_ARRAY(Name, ctype, field, count)
#define NMPCM_MESSAGE_END(Name)
#include "nmpcm/protocol/messages.def"
#undef NMPCM_MESSAGE
#undef NMPCM_FIELD
#undef NMPCM_ARRAY
#undef NMPCM_MESSAGE_END
  }
  return false;
}

// Why the decoder dropped a frame.
enum class DropReason : uint8_t {
  kBadCrc,           // CRC-32C mismatch
  kBadLength,        // shorter than header + CRC, payload_len disagrees with the frame or the type
  kUnknownType,      // msg_type not in messages.def
  kVersionMismatch,  // protocol_version != kProtocolVersion
  kOverflow,         // more than kMaxFrameBytes before a delimiter (discarded up to the next 0x00)
  kBadCobs,          // a COBS code byte points past the end of the frame
  kCount
};

// Short name of a drop reason ("bad_crc", ...).
constexpr const char* drop_reason_name(DropReason r) {
  switch (r) {
    case DropReason::kBadCrc:
      return "bad_crc";
    case DropReason::kBadLength:
      return "bad_length";
    case DropReason::kUnknownType:
      return "unknown_type";
    case DropReason::kVersionMismatch:
      return "version_mismatch";
    case DropReason::kOverflow:
      return "overflow";
    case DropReason::kBadCobs:
      return "bad_cobs";
    case DropReason::kCount:
      break;
  }
  return "?";
}

// What the decoder has seen since construction or reset().
struct DecoderStats {
  uint32_t frames_ok;                                         // frames handed to on_frame
  uint32_t dropped[static_cast<size_t>(DropReason::kCount)];  // frames dropped, by reason
  uint32_t bytes;                                             // bytes fed
  uint32_t empty_frames;  // delimiters with nothing before them (harmless, not drops)

  // All dropped frames, every reason.
  uint32_t dropped_total() const {
    uint32_t s = 0;
    for (uint32_t d : dropped) {
      s += d;
    }
    return s;
  }
  // Frames dropped for reason r.
  uint32_t dropped_for(DropReason r) const { return dropped[static_cast<size_t>(r)]; }
};

// Streaming frame decoder: feed it bytes in any chunking; it calls on_frame
// for every valid frame. A fixed buffer of kMaxFrameBytes, no heap. After
// garbage it resynchronises at the next 0x00 (garbage without a 0x00 costs
// at most the frame it runs into).
class Decoder {
 public:
  Decoder() { reset(); }

  // Feeds data[0..n). Calls on_frame(const FrameView&) for each valid frame
  // completed by these bytes; the view is valid only during the call.
  template <class OnFrame>
  void feed(const uint8_t* data, size_t n, OnFrame&& on_frame) {
    for (size_t i = 0; i < n; ++i) {
      const uint8_t b = data[i];
      ++stats_.bytes;
      if (b != 0x00) {
        if (overflowed_) {
          continue;  // discarding up to the next delimiter
        }
        if (len_ >= sizeof(buf_)) {
          overflowed_ = true;
          drop(DropReason::kOverflow);
          continue;
        }
        buf_[len_++] = b;
        continue;
      }
      // Delimiter: one frame (or nothing, or the tail of an overflow) ends here.
      if (overflowed_) {
        overflowed_ = false;
      } else if (len_ == 0) {
        ++stats_.empty_frames;
      } else {
        finish_frame(on_frame);
      }
      len_ = 0;
    }
  }

  // Counters since construction or the last reset().
  const DecoderStats& stats() const { return stats_; }

  // Forgets a partial frame and zeroes the counters.
  void reset() {
    std::memset(&stats_, 0, sizeof(stats_));
    len_ = 0;
    overflowed_ = false;
  }

  // Forgets a partial frame but keeps the counters (e.g. after a link reconnect).
  void discard_partial() {
    len_ = 0;
    overflowed_ = false;
  }

 private:
  void drop(DropReason r) { ++stats_.dropped[static_cast<size_t>(r)]; }

  template <class OnFrame>
  void finish_frame(OnFrame&& on_frame) {
    size_t raw_len = 0;
    // In place: the decoded frame is never longer than the encoded one.
    const CobsStatus cs = cobs_decode(buf_, len_, buf_, sizeof(buf_), &raw_len);
    if (cs != CobsStatus::kOk) {
      drop(DropReason::kBadCobs);
      return;
    }
    if (raw_len < kHeaderBytes + kCrcBytes || raw_len > kMaxRawFrameBytes) {
      drop(DropReason::kBadLength);
      return;
    }
    const size_t body_len = raw_len - kCrcBytes;
    uint32_t crc_wire = 0;
    detail::get<uint32_t>(buf_ + body_len, &crc_wire);
    if (crc32c(buf_, body_len) != crc_wire) {
      drop(DropReason::kBadCrc);
      return;
    }
    FrameView f{};
    uint8_t raw_type = 0;
    const uint8_t* p = buf_;
    p = detail::get<uint8_t>(p, &f.version);
    p = detail::get<uint8_t>(p, &raw_type);
    p = detail::get<uint16_t>(p, &f.seq);
    p = detail::get<uint16_t>(p, &f.payload_len);
    if (f.version != kProtocolVersion) {
      drop(DropReason::kVersionMismatch);
      return;
    }
    if (!is_known_type(raw_type)) {
      drop(DropReason::kUnknownType);
      return;
    }
    f.type = static_cast<MsgType>(raw_type);
    if (f.payload_len != body_len - kHeaderBytes || f.payload_len != payload_size(f.type)) {
      drop(DropReason::kBadLength);
      return;
    }
    f.payload = p;
    ++stats_.frames_ok;
    on_frame(static_cast<const FrameView&>(f));
  }

  uint8_t buf_[kMaxFrameBytes];  // encoded bytes of the current frame, decoded in place
  size_t len_;                   // bytes in buf_
  bool overflowed_;              // discarding until the next 0x00
  DecoderStats stats_;
};

// True if none of v[0..n) is NaN or +-Inf. Checks the exponent bits, so it
// also holds under -ffast-math.
inline bool finite_all(const float* v, size_t n) {
  for (size_t i = 0; i < n; ++i) {
    uint32_t bits;
    std::memcpy(&bits, &v[i], sizeof(bits));
    if ((bits & 0x7F800000u) == 0x7F800000u) {
      return false;
    }
  }
  return true;
}

}  // namespace nmpcm::protocol
