// Message structs of the NMPCM-HIL wire protocol, generated from messages.def.
// Usable on the MCU: no heap, no exceptions, fixed sizes.
#pragma once

#include <cstddef>
#include <cstdint>

namespace nmpcm::protocol {

// Bumped on any change of framing or header layout.
inline constexpr uint8_t kProtocolVersion = 1;

enum class MsgType : uint8_t {
#define NMPCM_MESSAGE(Name, id) k##Name = id,
#define NMPCM_FIELD(Name, ctype, field)
#define NMPCM_ARRAY(Name, ctype, field, count)
#define NMPCM_MESSAGE_END(Name)
#include "nmpcm/protocol/messages.def"
#undef NMPCM_MESSAGE
#undef NMPCM_FIELD
#undef NMPCM_ARRAY
#undef NMPCM_MESSAGE_END
};

// One struct per message; field order and types exactly as in messages.def.
// The structs are never sent as memory: the codec encodes field by field.
#define NMPCM_MESSAGE(Name, id)                        \
  struct Name {                                        \
    static constexpr MsgType kType = MsgType::k##Name; \
    static constexpr const char* kName = #Name;
#define NMPCM_FIELD(Name, ctype, field) ctype field{};
#define NMPCM_ARRAY(Name, ctype, field, count) ctype field[count]{};
#define NMPCM_MESSAGE_END(Name) \
  }                             \
  ;
#include "nmpcm/protocol/messages.def"
#undef NMPCM_MESSAGE
#undef NMPCM_FIELD
#undef NMPCM_ARRAY
#undef NMPCM_MESSAGE_END

// ---- Enumerations carried in uint8_t / bit-set fields -------------------

enum class Board : uint8_t { kHost = 0, kQemuM7 = 1, kTeensy41 = 2 };

// Which controller produces the command.
enum class ControllerKind : uint8_t {
  kPid = 0,       // cascaded PID alone
  kNmpcPid = 1,   // the paper's NMPCM: NMPC (paper cost layout) with PID references
  kNmpcFull = 2,  // full-state tracking NMPC
  kHold = 3,      // host-side controllers (e.g. IPOPT) drive the plant; MCU only echoes
};

// SensorFrame.valid bits.
enum SensorValid : uint8_t {
  kValidImu = 1u << 0,
  kValidFlow = 1u << 1,
  kValidRange = 1u << 2,
  kValidTruth = 1u << 3,
};

// SensorFrame.ref_mode. kTrajectory: the reference is the uploaded trajectory at the frame's
// sim_time_us (the ref_* fields are the fallback when the MCU holds none).
enum class RefMode : uint8_t { kPosition = 0, kAttitude = 1, kTrajectory = 2 };

// TrajectorySegment.flags bits.
enum SegmentFlag : uint8_t {
  kSegmentAttitude = 1u << 0,  // axes roll, pitch, z, yaw (stick mode); else x, y, z, yaw
  kSegmentSmooth = 1u << 1,    // a trajectory (derivatives meaningful); else a held setpoint (step)
};

// TrajectoryBegin.loop_from: no loop (hold the last point); TrajectoryAck.index of a Begin.
inline constexpr uint8_t kNoLoop = 0xFF;
inline constexpr uint8_t kAckBegin = 0xFF;

// TrajectoryAck.reason.
enum class TrajectoryRefusal : uint8_t {
  kNone = 0,
  kTooManySegments = 1,  // segment_count 0 or above the MCU's table (TrajectoryAck.capacity)
  kBadCrc = 2,           // the segments' CRC-32C differs from TrajectoryBegin.segments_crc
  kBadIndex = 3,         // out of order, beyond segment_count, or no upload under way (id)
  kNonFinite = 4,        // a NaN or Inf coefficient
  kArmed = 5,            // uploads only while disarmed
  kBadSegment = 6,       // duration 0, unknown flag bits, a bad loop_from or id 0
  kBadLoopOffset = 7,  // loop_offset non-finite, beyond kMaxLoopOffset*, or non-zero without a loop
};

// TrajectoryBegin.loop_offset: the largest displacement per lap the MCU takes, per position
// axis [m] and in yaw [rad] (more is no flight; the clock's laps stay exact in float to 2^24).
inline constexpr float kMaxLoopOffsetM = 100.0f;
inline constexpr float kMaxLoopOffsetRad = 6.2831853f;

enum class Estimator : uint8_t { kTruth = 0, kEkf = 1 };

// MotorCommand.solver_status.
enum class SolverStatus : uint8_t {
  kOptimal = 0,
  kMaxIterations = 1,
  kInfeasible = 2,
  kNanDetected = 3,
  kNotRun = 4,  // PID only, disarmed or failsafe
};

// MotorCommand.flags bits.
enum CommandFlag : uint16_t {
  kFlagArmed = 1u << 0,
  kFlagFailsafe = 1u << 1,
  kFlagSaturated = 1u << 2,  // a rotor clipped by the mixer, an input or tilt bound hit
  kFlagFallback = 1u << 3,   // solver failed: command from the PID / shifted input
  kFlagEstimatorEkf = 1u << 4,
};

// Status.failsafe: why the failsafe latched.
enum class FailsafeReason : uint8_t {
  kNone = 0,
  kSensorTimeout = 1,
  kNonFinite = 2,
  kSolverFailures = 3,
  kCommanded = 4,
};

enum class ConfigRefusal : uint8_t {
  kNone = 0,
  kBadController = 1,
  kBadHorizon = 2,
  kBadTimeout = 3,
  kBadPeriod = 4,
  kBadMass = 5,
  kBadWeights = 6,
  kRearmNeedsDisarm = 7,
  kBadPidGains = 8,
  kBadSensorDelay =
      9,  // sensor_delays_valid not 0/1, or a delay non-finite, < 0 or beyond the EKF's history
};

// Config.pid_gains: the cascaded PID's gain set (the `pid` controller and the NMPC-PID
// layout's reference source).
enum class PidGains : uint8_t {
  kTuned = 0,  // core::CascadedPid's default gains (tuned on the paper step)
  kPaper = 1,  // the paper's own PID (core::PaperPid)
};

// HelloAck.capabilities bits.
enum Capability : uint32_t {
  kCapNmpc = 1u << 0,
  kCapEkf = 1u << 1,
  kCapInstructionCount = 1u << 2,  // solve_cycles are emulated instructions (QEMU -icount)
};

}  // namespace nmpcm::protocol
