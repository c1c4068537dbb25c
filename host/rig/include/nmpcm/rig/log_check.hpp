// `nmpcm-rig check LOG [--truncate]`: validates a run log event by event at the
// byte level (LCM log framing: sync word, event number, timestamp, channel and
// data lengths), decodes every event as its channel's type, requires the manifest
// first, and reconciles the recorded wire bytes with the session_end counters.
// With truncate, a log whose tail is damaged (a kill mid-write) is cut back to its
// last good event.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace nmpcm::rig {

struct LogCheckResult {
  bool ok = false;          // every event decodes, manifest first, counters reconcile
  bool readable = false;    // no framing or decode error (a missing session_end is allowed)
  int64_t events = 0;       // [-] good events
  int64_t good_bytes = 0;   // [B] length of the good prefix
  int64_t file_bytes = 0;   // [B] file size
  int64_t bad_offset = -1;  // [B] offset of the first bad event, -1 if none
  bool has_end = false;     // a session_end event was found
  bool truncated = false;   // the file was cut to good_bytes
  std::vector<std::string> problems;  // human-readable, first one first
  std::vector<std::string> notes;     // counters checked
};

// Checks the log at path; with truncate and a bad tail, cuts the file to the good
// prefix (then re-checks it). Throws nothing: an unopenable file is a problem.
LogCheckResult check_log_file(const std::string& path, bool truncate);

}  // namespace nmpcm::rig
