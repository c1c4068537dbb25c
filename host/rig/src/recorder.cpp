#include "nmpcm/rig/recorder.hpp"

#include <pthread.h>
#include <sched.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstring>

#include "nmpcm/protocol/codec.hpp"

namespace nmpcm::rig {

Recorder::Recorder(const std::string& path) : path_(path) {
  log_ = std::make_unique<lcm::LogFile>(path, "w");
  if (!log_->good()) throw LogError("recorder: cannot create log file '" + path + "'");
}

namespace {

// One event in the ring: header, channel name, data.
struct RingHeader {
  int64_t utime_us;
  uint32_t channel_len;
  uint32_t data_len;
};

}  // namespace

Recorder::~Recorder() {
  try {
    stop_writer_thread();
  } catch (const std::exception&) {
  }
}

void Recorder::write_raw(const char* channel, int64_t utime_us, const void* data, int n) {
  if (!log_) throw LogError("recorder: write after close on " + path_);
  if (holding_) {
    const auto* b = static_cast<const uint8_t*>(data);
    held_.push_back(Held{channel, utime_us, std::vector<uint8_t>(b, b + n)});
    return;
  }
  if (writer_.joinable()) {
    if (writer_error_) std::rethrow_exception(writer_error_);
    RingHeader h{utime_us, static_cast<uint32_t>(std::strlen(channel)), static_cast<uint32_t>(n)};
    const size_t need = sizeof(h) + h.channel_len + h.data_len;
    if (need > ring_size_)
      throw LogError("recorder: event larger than the writer's ring on " + path_);
    // Wait (rarely: the ring holds seconds of events) until the writer made room.
    while (ring_size_ -
               (head_.load(std::memory_order_relaxed) - tail_.load(std::memory_order_acquire)) <
           need) {
      ++ring_waits_;
      wake_.notify_one();
      std::this_thread::sleep_for(std::chrono::microseconds(200));
      if (writer_error_) std::rethrow_exception(writer_error_);
    }
    // The whole event is copied in, then published at once (the writer never sees half).
    uint64_t at = head_.load(std::memory_order_relaxed);
    ring_put(at, &h, sizeof(h));
    ring_put(at + sizeof(h), channel, h.channel_len);
    ring_put(at + sizeof(h) + h.channel_len, data, h.data_len);
    head_.store(at + need, std::memory_order_release);
    return;
  }
  write_event(channel, utime_us, data, n);
}

void Recorder::ring_put(uint64_t pos, const void* data, size_t n) {
  const size_t at = static_cast<size_t>(pos % ring_size_);
  const size_t first = std::min(n, ring_size_ - at);
  const auto* b = static_cast<const uint8_t*>(data);
  std::memcpy(ring_.get() + at, b, first);
  std::memcpy(ring_.get(), b + first, n - first);
}

void Recorder::ring_get(uint64_t pos, void* out, size_t n) const {
  const size_t at = static_cast<size_t>(pos % ring_size_);
  const size_t first = std::min(n, ring_size_ - at);
  auto* b = static_cast<uint8_t*>(out);
  std::memcpy(b, ring_.get() + at, first);
  std::memcpy(b + first, ring_.get(), n - first);
}

void Recorder::start_writer_thread(size_t capacity_bytes) {
  if (writer_.joinable() || !log_) return;
  // Not zeroed (a 16 MB memset under load took long enough to trip the firmware's
  // 50 ms sensor timeout between arming and the first frame); pages fault in as used.
  ring_size_ = std::max<size_t>(capacity_bytes, 4096);
  ring_.reset(new uint8_t[ring_size_]);
  head_ = 0;
  tail_ = 0;
  stop_ = false;
  writer_error_ = nullptr;
  writer_ = std::thread([this] { writer_loop(); });
}

void Recorder::stop_writer_thread() {
  if (!writer_.joinable()) return;
  {
    std::lock_guard<std::mutex> lk(wake_mutex_);
    stop_ = true;
  }
  wake_.notify_one();
  writer_.join();
  ring_.reset();
  ring_size_ = 0;
  if (writer_error_) {
    auto e = writer_error_;
    writer_error_ = nullptr;
    std::rethrow_exception(e);
  }
}

void Recorder::writer_loop() {
  // The session's thread may be SCHED_FIFO and pinned (RealtimeGuard) and this one
  // inherited that: back to the normal scheduler, on every CPU.
  sched_param p{};
  ::pthread_setschedparam(::pthread_self(), SCHED_OTHER, &p);
  cpu_set_t all;
  CPU_ZERO(&all);
  for (long c = 0, n = ::sysconf(_SC_NPROCESSORS_ONLN); c < n && c < CPU_SETSIZE; ++c)
    CPU_SET(static_cast<int>(c), &all);
  ::sched_setaffinity(0, sizeof(all), &all);
  std::vector<uint8_t> channel, data;
  try {
    for (;;) {
      const uint64_t h = head_.load(std::memory_order_acquire);
      uint64_t t = tail_.load(std::memory_order_relaxed);
      while (t < h) {
        RingHeader hd{};
        ring_get(t, &hd, sizeof(hd));
        channel.resize(hd.channel_len + 1);
        ring_get(t + sizeof(hd), channel.data(), hd.channel_len);
        channel[hd.channel_len] = 0;
        data.resize(hd.data_len);
        ring_get(t + sizeof(hd) + hd.channel_len, data.data(), hd.data_len);
        t += sizeof(hd) + hd.channel_len + hd.data_len;
        tail_.store(t, std::memory_order_release);
        write_event(reinterpret_cast<const char*>(channel.data()), hd.utime_us, data.data(),
                    static_cast<int>(hd.data_len));
      }
      if (stop_.load() && tail_.load() == head_.load(std::memory_order_acquire)) break;
      std::unique_lock<std::mutex> lk(wake_mutex_);
      wake_.wait_for(lk, std::chrono::milliseconds(10), [&] { return stop_.load(); });
    }
    flush();
  } catch (...) {
    writer_error_ = std::current_exception();
  }
}

void Recorder::write_event(const char* channel, int64_t utime_us, const void* data, int n) {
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
  } else if (std::chrono::steady_clock::now() - last_flush_ >=
             std::chrono::milliseconds(kFlushEveryMs)) {
    flush();
  }
}

void Recorder::release_held() {
  holding_ = false;
  std::vector<Held> held;
  held.swap(held_);
  for (const Held& h : held)
    write_raw(h.channel.c_str(), h.utime_us, h.data.data(), static_cast<int>(h.data.size()));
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
  stop_writer_thread();
  if (!held_.empty() && log_) release_held();
  log_.reset();
}

namespace {

template <class Msg>
Msg decode_event(const lcm::LogEvent& ev, const std::string& path) {
  Msg m;
  if (m.decode(ev.data, 0, ev.datalen) < 0) {
    throw LogError("log '" + path + "': event " + std::to_string(ev.eventnum) + " on " +
                   ev.channel + " does not decode as " + Msg::getTypeName() +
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
    } else if (ch == kChTrajBegin) {
      out.traj_begins.push_back(decode_event<nmpcm_lcm::trajectory_begin_t>(*ev, path));
    } else if (ch == kChTrajSegment) {
      out.traj_segments.push_back(decode_event<nmpcm_lcm::trajectory_segment_t>(*ev, path));
    } else if (ch == kChTrajAck) {
      out.traj_acks.push_back(decode_event<nmpcm_lcm::trajectory_ack_t>(*ev, path));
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
  if (!out.has_manifest)
    throw LogError("log '" + path + "': no " + std::string(kChManifest) +
                   " event (not an nmpcm-rig log?)");
  return out;
}

std::string check_log_compatible(const RunLog& log) {
  char buf[256];
  const auto ours = static_cast<uint32_t>(protocol::kSchemaHash);
  const auto theirs = static_cast<uint32_t>(log.manifest.schema_hash);
  if (theirs != ours) {
    std::snprintf(
        buf, sizeof(buf),
        "log schema hash 0x%08x (protocol v%d) differs from this rig's schema hash 0x%08x "
        "(protocol v%d): the log was recorded with another messages.def",
        theirs, log.manifest.protocol_version, ours, int{protocol::kProtocolVersion});
    return buf;
  }
  if (log.manifest.log_format != kLogFormat) {
    std::snprintf(buf, sizeof(buf), "log format %d differs from this rig's log format %d",
                  log.manifest.log_format, kLogFormat);
    return buf;
  }
  return {};
}

}  // namespace nmpcm::rig
