#include "nmpcm/rig/log_check.hpp"

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "nmpcm/protocol/codec.hpp"
#include "nmpcm/rig/recorder.hpp"

namespace nmpcm::rig {

namespace {

constexpr uint32_t kLcmSync = 0xEDA1DA01u;  // LCM log event sync word (big endian)

uint64_t be(const uint8_t* p, int n) {
  uint64_t v = 0;
  for (int i = 0; i < n; ++i) v = (v << 8) | p[i];
  return v;
}

template <class Msg>
bool decodes(const uint8_t* data, int n) {
  Msg m;
  return m.decode(data, 0, n) == n;
}

bool decodes_as_channel(const std::string& ch, const uint8_t* d, int n, bool* known) {
  *known = true;
  if (ch == kChManifest) return decodes<nmpcm_lcm::manifest_t>(d, n);
  if (ch == kChTruth) return decodes<nmpcm_lcm::truth_t>(d, n);
  if (ch == kChSensor) return decodes<nmpcm_lcm::sensor_frame_t>(d, n);
  if (ch == kChCommand) return decodes<nmpcm_lcm::motor_command_t>(d, n);
  if (ch == kChStatus) return decodes<nmpcm_lcm::status_t>(d, n);
  if (ch == kChTiming) return decodes<nmpcm_lcm::timing_t>(d, n);
  if (ch == kChWireTx || ch == kChWireRx) return decodes<nmpcm_lcm::wire_bytes_t>(d, n);
  if (ch == kChSessionEnd) return decodes<nmpcm_lcm::session_end_t>(d, n);
  if (ch == kChReliability) return decodes<nmpcm_lcm::reliability_t>(d, n);
  if (ch == kChMcuReset) return decodes<nmpcm_lcm::mcu_reset_t>(d, n);
  if (ch == kChTrajBegin) return decodes<nmpcm_lcm::trajectory_begin_t>(d, n);
  if (ch == kChTrajSegment) return decodes<nmpcm_lcm::trajectory_segment_t>(d, n);
  if (ch == kChTrajAck) return decodes<nmpcm_lcm::trajectory_ack_t>(d, n);
  *known = false;
  return true;
}

LogCheckResult check_bytes(const std::vector<uint8_t>& b) {
  LogCheckResult r;
  r.file_bytes = static_cast<int64_t>(b.size());
  size_t off = 0;
  bool manifest_first = false;
  bool record_wire = false;
  uint64_t wire_tx_events = 0;
  protocol::Decoder rx;
  nmpcm_lcm::session_end_t end{};
  constexpr size_t kHeader = 4 + 8 + 8 + 4 + 4;
  while (off < b.size()) {
    const auto bad = [&](const std::string& why) {
      r.bad_offset = static_cast<int64_t>(off);
      r.problems.push_back("event " + std::to_string(r.events) + " at byte offset " +
                           std::to_string(off) + ": " + why);
    };
    if (b.size() - off < kHeader) {
      bad("truncated event header (" + std::to_string(b.size() - off) + " of " +
          std::to_string(kHeader) + " bytes)");
      break;
    }
    const uint8_t* p = b.data() + off;
    if (be(p, 4) != kLcmSync) {
      bad("no LCM sync word");
      break;
    }
    const uint64_t chan_len = be(p + 20, 4);
    const uint64_t data_len = be(p + 24, 4);
    if (chan_len == 0 || chan_len > 256) {
      bad("implausible channel length " + std::to_string(chan_len));
      break;
    }
    if (b.size() - off - kHeader < chan_len + data_len) {
      bad("truncated event (needs " + std::to_string(kHeader + chan_len + data_len) + " bytes, " +
          std::to_string(b.size() - off) + " left)");
      break;
    }
    const std::string ch(reinterpret_cast<const char*>(p + kHeader), chan_len);
    const uint8_t* data = p + kHeader + chan_len;
    const int n = static_cast<int>(data_len);
    bool known = false;
    if (!decodes_as_channel(ch, data, n, &known)) {
      bad("does not decode as the type of channel " + ch);
      break;
    }
    if (r.events == 0) {
      if (ch != kChManifest) {
        bad("the first event is on " + ch + ", not " + kChManifest);
        break;
      }
      manifest_first = true;
      nmpcm_lcm::manifest_t m;
      m.decode(data, 0, n);
      record_wire = m.json.find("\"record_wire\":true") != std::string::npos;
    }
    if (!known) r.notes.push_back("unknown channel " + ch + " (kept)");
    if (ch == kChWireTx) ++wire_tx_events;
    if (ch == kChWireRx) {
      nmpcm_lcm::wire_bytes_t w;
      w.decode(data, 0, n);
      rx.feed(w.data.data(), w.data.size(), [](const protocol::FrameView&) {});
    }
    if (ch == kChSessionEnd) {
      end.decode(data, 0, n);
      r.has_end = true;
    }
    off += kHeader + chan_len + data_len;
    ++r.events;
    r.good_bytes = static_cast<int64_t>(off);
  }
  r.readable = r.bad_offset < 0 && manifest_first;
  if (r.events == 0 && r.bad_offset < 0) r.problems.push_back("empty log");
  if (!r.has_end)
    r.problems.push_back("no " + std::string(kChSessionEnd) +
                         " event (the run did not end cleanly)");
  bool counters_ok = true;
  if (r.has_end && record_wire) {
    const auto& st = rx.stats();
    const auto check = [&](const char* what, int64_t recorded, int64_t counted) {
      r.notes.push_back(std::string(what) + ": session_end " + std::to_string(counted) +
                        ", recorded " + std::to_string(recorded));
      if (recorded != counted) {
        counters_ok = false;
        r.problems.push_back(std::string(what) + " do not reconcile: session_end says " +
                             std::to_string(counted) + ", the recorded wire bytes give " +
                             std::to_string(recorded));
      }
    };
    check("frames sent", static_cast<int64_t>(wire_tx_events), end.frames_sent);
    check("frames received", st.frames_ok, end.frames_received);
    check("CRC errors", st.dropped_for(protocol::DropReason::kBadCrc), end.crc_errors);
  } else if (r.has_end) {
    r.notes.push_back("no wire bytes recorded (--no-wire): frame counters not reconciled");
  }
  r.ok = r.readable && r.has_end && counters_ok;
  return r;
}

}  // namespace

LogCheckResult check_log_file(const std::string& path, bool truncate) {
  std::ifstream f(path, std::ios::binary);
  if (!f) {
    LogCheckResult r;
    r.problems.push_back("cannot open '" + path + "'");
    return r;
  }
  const std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(f)),
                                   std::istreambuf_iterator<char>());
  f.close();
  LogCheckResult r = check_bytes(bytes);
  if (truncate && r.bad_offset >= 0 && r.events > 0) {
    std::error_code ec;
    std::filesystem::resize_file(path, static_cast<uintmax_t>(r.good_bytes), ec);
    if (ec) {
      r.problems.push_back("cannot truncate '" + path + "': " + ec.message());
      return r;
    }
    const int64_t cut_at = r.good_bytes;
    const int64_t was = r.file_bytes;
    r = check_bytes(std::vector<uint8_t>(bytes.begin(), bytes.begin() + cut_at));
    r.truncated = true;
    r.notes.push_back("truncated from " + std::to_string(was) + " to " + std::to_string(cut_at) +
                      " bytes");
  }
  return r;
}

}  // namespace nmpcm::rig
