// Writes the LCM types of the recorded wire messages (sensor_frame_t,
// motor_command_t, status_t, trajectory_begin_t, trajectory_segment_t,
// trajectory_ack_t) from protocol messages.def, so each message is
// defined once: the same fields, in the same order, each widened to an LCM type
// that holds it (LCM has no unsigned types), plus the record's own fields
// (utime first; motor_command_t ends with apply_utime). Run at build time by
// host/lcmtypes/CMakeLists.txt: nmpcm-wire-lcm-gen OUT_DIR.
#include <cstdint>
#include <cstdio>
#include <string>
#include <type_traits>

#include "nmpcm/protocol/messages.hpp"

namespace {

// The LCM type that holds every value of a wire field's C type.
template <class T>
const char* lcm_type() {
  if constexpr (std::is_same_v<T, float>) return "float";
  if constexpr (std::is_same_v<T, uint8_t>) return "int16_t";
  if constexpr (std::is_same_v<T, uint16_t>) return "int32_t";
  if constexpr (std::is_same_v<T, uint32_t> || std::is_same_v<T, uint64_t>) return "int64_t";
  if constexpr (std::is_same_v<T, char>) return "byte";
}

// The record of one wire message: its LCM name, channel and the fields around the wire's.
struct Record {
  const char* message;  // messages.def name
  const char* lcm_name;
  const char* about;   // the comment above the struct
  const char* suffix;  // fields after the wire's ("" = none)
};

constexpr Record kRecords[] = {
    {"SensorFrame", "sensor_frame_t",
     "Channel NMPCM_SENSOR: the SensorFrame the rig sent.\n"
     "// Event timestamp = simulation time [us].",
     ""},
    {"MotorCommand", "motor_command_t",
     "Channel NMPCM_COMMAND: the MotorCommand the rig received, plus when the rig\n"
     "// applied it to the motor model. Event timestamp = simulation time [us] at which\n"
     "// the command was received (lockstep: the tick's time).",
     "  int64_t apply_utime;  // [us] simulation time the rig applied it (after the delay "
     "policy)\n"},
    {"Status", "status_t",
     "Channel NMPCM_STATUS: the Status heartbeat of the firmware.\n"
     "// Event timestamp = simulation time [us] of reception.",
     ""},
    {"TrajectoryBegin", "trajectory_begin_t",
     "Channel NMPCM_TRAJ_BEGIN: the start of a trajectory upload the rig sent (at every\n"
     "// arming; its resends are in NMPCM_WIRE_TX). Event timestamp = sim time [us] sent.",
     ""},
    {"TrajectorySegment", "trajectory_segment_t",
     "Channel NMPCM_TRAJ_SEGMENT: one segment of the trajectory upload the rig sent (its\n"
     "// resends are in NMPCM_WIRE_TX). Event timestamp = simulation time [us] when sent.",
     ""},
    {"TrajectoryAck", "trajectory_ack_t",
     "Channel NMPCM_TRAJ_ACK: the firmware's answer to a TrajectoryBegin or Segment.\n"
     "// Event timestamp = simulation time [us] of reception.",
     ""},
};

std::string fields_of(const std::string& message) {
  std::string out;
  char line[160];
#define NMPCM_MESSAGE(Name, id) if (message == #Name) {
#define NMPCM_FIELD(Name, ctype, field)                                      \
  std::snprintf(line, sizeof line, "  %s %s;\n", lcm_type<ctype>(), #field); \
  out += line;
#define NMPCM_ARRAY(Name, ctype, field, count)                                          \
  std::snprintf(line, sizeof line, "  %s %s[%d];\n", lcm_type<ctype>(), #field, count); \
  out += line;
#define NMPCM_MESSAGE_END(Name) }
#include "nmpcm/protocol/messages.def"
#undef NMPCM_MESSAGE
#undef NMPCM_FIELD
#undef NMPCM_ARRAY
#undef NMPCM_MESSAGE_END
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: nmpcm-wire-lcm-gen OUT_DIR\n");
    return 2;
  }
  for (const Record& r : kRecords) {
    const std::string path = std::string(argv[1]) + "/" + r.lcm_name + ".lcm";
    FILE* f = std::fopen(path.c_str(), "w");
    if (!f) {
      std::fprintf(stderr, "nmpcm-wire-lcm-gen: cannot write %s\n", path.c_str());
      return 1;
    }
    const std::string fields = fields_of(r.message);
    std::fprintf(f,
                 "package nmpcm_lcm;\n\n"
                 "// Generated from protocol/include/nmpcm/protocol/messages.def (%s) by\n"
                 "// host/lcmtypes/wire_lcm_gen.cpp; units and meaning of the fields are there.\n"
                 "// %s\n"
                 "struct %s\n{\n  int64_t utime;  // [us] simulation time\n%s%s}\n",
                 r.message, r.about, r.lcm_name, fields.c_str(), r.suffix);
    if (std::fclose(f) != 0 || fields.empty()) {
      std::fprintf(stderr, "nmpcm-wire-lcm-gen: %s: no fields of %s\n", path.c_str(), r.message);
      return 1;
    }
  }
  return 0;
}
