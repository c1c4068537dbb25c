// One rig session: handshake, arming, then the scenario in lockstep with the
// MCU (the physics waits for the command answering each SensorFrame), every
// frame recorded, the report written at the end.
#pragma once

#include <cstdint>
#include <string>

#include <nlohmann/json.hpp>

#include "nmpcm/rig/session_options.hpp"

namespace nmpcm::rig {

// The typed options of a session are in session_options.hpp: the command line
// parses its text once into SessionOptions; the session only checks how they combine.

// Exit status of `nmpcm-rig run` when --on-reset stop ended the run.
inline constexpr int kExitStoppedOnReset = 3;

struct SessionResult {
  std::string out_dir;      // where report.json, report.md and run.lcm are
  std::string log_path;     // OUT/run.lcm
  nlohmann::json report;    // the content of report.json
  nlohmann::json manifest;  // the manifest's JSON (every parameter)
};

// Runs a session to the end of the scenario. Writes OUT/run.lcm, OUT/report.json,
// OUT/report.md. Throws SessionError (the log then ends with a session_end event
// carrying the error, and no report is written).
SessionResult run_session(const SessionOptions& options);

// Options to run the session of a recorded manifest again (replay --rerun).
// Throws SessionError when a key is missing or a value does not parse.
SessionOptions options_from_manifest(const nlohmann::json& manifest);

}  // namespace nmpcm::rig
