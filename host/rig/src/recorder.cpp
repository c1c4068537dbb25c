#include "nmpcm/rig/recorder.hpp"

#include <cstdio>
#include <cstring>

#include "nmpcm/protocol/codec.hpp"

namespace nmpcm::rig {

Recorder::Recorder(const std::string& path) : path_(path) {
  log_ = std::make_unique<lcm::LogFile>(path, "w");
  if (!log_->good()) throw LogError("recorder: cannot create log file '" + path + "'");
}

void Recorder::write_raw(const char* channel, int64_t utime_us, const void* data, int n) {
  if (!log_) throw LogError("recorder: write after close on " + path_);
  if (holding_) {
    const auto* b = static_cast<const uint8_t*>(data);
    held_.push_back(Held{channel, utime_us, std::vector<uint8_t>(b, b + n)});
    return;
  }
  lcm::LogEvent ev{};
  ev.eventnum = events_;
  ev.timestamp = utime_us;
  ev.channel = channel;
  ev.datalen = n;
  ev.data = const_cast<void*>(data);  // LogFile's API takes non-const; it only reads.
  if (log_->writeEvent(&ev) != 0) throw LogError("recorder: write failed on " + path_);
  ++events_;
  // Flushed every few hundred events: a crash or a kill loses at most a
  // fraction of a second of simulated time, and the log stays readable.
  if (events_ % kFlushEvery == 0) {
    flush();
  } else if (std::chrono::steady_clock::now() - last_flush_ >= std::chrono::milliseconds(kFlushEveryMs)) {
    flush();
  }
}

void Recorder::release_held() {
  holding_ = false;
  std::vector<Held> held;
  held.swap(held_);
  for (const Held& h : held) write_raw(h.channel.c_str(), h.utime_us, h.data.data(), static_cast<int>(h.data.size()));
}

void Recorder::flush() {
  if (log_ && log_->getFilePtr()) std::fflush(log_->getFilePtr());
  last_flush_ = std::chrono::steady_clock::now();
}

void Recorder::write_wire(const char* channel, int64_t utime_us, const uint8_t* data, size_t n) {
  wire_.utime = utime_us;
  wire_.size = static_cast<int32_t>(n);
  wire_.data.assign(data, data + n);
  write(channel, utime_us, wire_);
}

void Recorder::close() {
  if (!held_.empty() && log_) release_held();
  log_.reset();
}

namespace {

template <class Msg>
Msg decode_event(const lcm::LogEvent& ev, const std::string& path) {
  Msg m;
  if (m.decode(ev.data, 0, ev.datalen) < 0) {
    throw LogError("log '" + path + "': event " + std::to_string(ev.eventnum) + " on " + ev.channel +
                   " does not decode as " + Msg::getTypeName() +
                   " (written by another recording format?)");
  }
  return m;
}

}  // namespace

RunLog read_log(const std::string& path) {
  if (FILE* f = std::fopen(path.c_str(), "rb")) {
    std::fclose(f);
  } else {
    throw LogError("log '" + path + "': cannot open (" + std::strerror(errno) + ")");
  }
  lcm::LogFile log(path, "r");
  if (!log.good()) throw LogError("log '" + path + "': not a readable LCM log");
  RunLog out;
  while (const lcm::LogEvent* ev = log.readNextEvent()) {
    ++out.events;
    const std::string& ch = ev->channel;
    if (ch == kChManifest) {
      out.manifest = decode_event<nmpcm_lcm::manifest_t>(*ev, path);
      out.has_manifest = true;
    } else if (ch == kChTruth) {
      out.truth.push_back(decode_event<nmpcm_lcm::truth_t>(*ev, path));
    } else if (ch == kChSensor) {
      out.sensors.push_back(decode_event<nmpcm_lcm::sensor_frame_t>(*ev, path));
    } else if (ch == kChCommand) {
      out.commands.push_back(decode_event<nmpcm_lcm::motor_command_t>(*ev, path));
    } else if (ch == kChStatus) {
      out.status.push_back(decode_event<nmpcm_lcm::status_t>(*ev, path));
    } else if (ch == kChTiming) {
      out.timing.push_back(decode_event<nmpcm_lcm::timing_t>(*ev, path));
    } else if (ch == kChWireTx) {
      out.wire_tx.push_back(decode_event<nmpcm_lcm::wire_bytes_t>(*ev, path));
    } else if (ch == kChWireRx) {
      out.wire_rx.push_back(decode_event<nmpcm_lcm::wire_bytes_t>(*ev, path));
    } else if (ch == kChMcuReset) {
      out.mcu_resets.push_back(decode_event<nmpcm_lcm::mcu_reset_t>(*ev, path));
    } else if (ch == kChReliability) {
      out.reliability = decode_event<nmpcm_lcm::reliability_t>(*ev, path);
      out.has_reliability = true;
    } else if (ch == kChSessionEnd) {
      out.end = decode_event<nmpcm_lcm::session_end_t>(*ev, path);
      out.has_end = true;
    } else {
      ++out.unknown_events;
    }
  }
  if (!out.has_manifest) throw LogError("log '" + path + "': no " + std::string(kChManifest) + " event (not an nmpcm-rig log?)");
  return out;
}

std::string check_log_compatible(const RunLog& log) {
  char buf[256];
  const auto ours = static_cast<uint32_t>(protocol::kSchemaHash);
  const auto theirs = static_cast<uint32_t>(log.manifest.schema_hash);
  if (theirs != ours) {
    std::snprintf(buf, sizeof(buf),
                  "log schema hash 0x%08x (protocol v%d) differs from this rig's schema hash 0x%08x "
                  "(protocol v%d): the log was recorded with another messages.def",
                  theirs, log.manifest.protocol_version, ours, int{protocol::kProtocolVersion});
    return buf;
  }
  if (log.manifest.log_format != kLogFormat) {
    std::snprintf(buf, sizeof(buf), "log format %d differs from this rig's log format %d", log.manifest.log_format,
                  kLogFormat);
    return buf;
  }
  return {};
}

}  // namespace nmpcm::rig
