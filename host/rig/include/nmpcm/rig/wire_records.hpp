// The log's records of wire messages (nmpcm_lcm::sensor_frame_t, motor_command_t,
// status_t: generated from messages.def by host/lcmtypes/wire_lcm_gen.cpp, same
// field names, each widened to a signed LCM type) and the messages, copied into
// each other field by field by code generated from the same messages.def: a field
// added there is recorded and replayed without an edit here.
#pragma once

#include <type_traits>

#include "nmpcm/protocol/messages.hpp"

namespace nmpcm::rig {

// to_record(message, &record): every wire field into the record (the record's own
// fields, utime and the like, are the caller's).
#define NMPCM_MESSAGE(Name, id) \
  template <class Record>       \
  void to_record(const protocol::Name& in, Record* out) {
#define NMPCM_FIELD(Name, ctype, field) out->field = in.field;
#define NMPCM_ARRAY(Name, ctype, field, count) \
  for (int i = 0; i < (count); ++i) out->field[i] = in.field[i];
#define NMPCM_MESSAGE_END(Name) }
#include "nmpcm/protocol/messages.def"
#undef NMPCM_MESSAGE
#undef NMPCM_FIELD
#undef NMPCM_ARRAY
#undef NMPCM_MESSAGE_END

// from_record(record, &message): the wire fields back (replay --redrive).
#define NMPCM_MESSAGE(Name, id) \
  template <class Record>       \
  void from_record(const Record& in, protocol::Name* out) {
#define NMPCM_FIELD(Name, ctype, field) out->field = static_cast<ctype>(in.field);
#define NMPCM_ARRAY(Name, ctype, field, count) \
  for (int i = 0; i < (count); ++i) out->field[i] = static_cast<ctype>(in.field[i]);
#define NMPCM_MESSAGE_END(Name) }
#include "nmpcm/protocol/messages.def"
#undef NMPCM_MESSAGE
#undef NMPCM_FIELD
#undef NMPCM_ARRAY
#undef NMPCM_MESSAGE_END

// visit_wire_fields<Message>(record, f): f(name, record.field, count) for every wire
// field of the record, in messages.def order (count 1 for a scalar); CSV export.
#define NMPCM_MESSAGE(Name, id)                                                              \
  template <class Msg, class Record, class F>                                                \
  std::enable_if_t<std::is_same_v<Msg, protocol::Name>> visit_wire_fields(const Record& rec, \
                                                                          F&& f) {
#define NMPCM_FIELD(Name, ctype, field) f(#field, rec.field, 1);
#define NMPCM_ARRAY(Name, ctype, field, count) f(#field, rec.field, count);
#define NMPCM_MESSAGE_END(Name) }
#include "nmpcm/protocol/messages.def"
#undef NMPCM_MESSAGE
#undef NMPCM_FIELD
#undef NMPCM_ARRAY
#undef NMPCM_MESSAGE_END

}  // namespace nmpcm::rig
