#include "nmpcm/faults/fault_layer.hpp"

#include <algorithm>
#include <cstdio>
#include <thread>

namespace nmpcm::faults {

namespace {

using Clock = std::chrono::steady_clock;
constexpr size_t kMaxEvents = 1u << 20;   // the event log stops growing here (counters do not)
constexpr size_t kMaxPartial = 1u << 16;  // a "frame" longer than this is passed on as is

std::string fmt_s(double t) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3f", t);
  return buf;
}

}  // namespace

FaultLayer::FaultLayer(std::unique_ptr<link::Transport> inner, const FaultSpec& spec)
    : inner_(std::move(inner)), spec_(spec), start_(Clock::now()) {
  // One generator per direction: the uplink's draws never shift the downlink's.
  for (int d = 0; d < kDirections; ++d) {
    lanes_[d].rng.seed(spec_.seed * 0x9E3779B97F4A7C15ull + static_cast<uint64_t>(d) + 1u);
  }
}

FaultLayer::~FaultLayer() = default;

double FaultLayer::uniform(Lane& l) {
  return static_cast<double>(l.rng() >> 11) * (1.0 / 9007199254740992.0);  // [0, 1)
}

double FaultLayer::link_time_s() const {
  if (mcu_time_set_ && (rig_time_ || inner_->has_virtual_clock()))
    return static_cast<double>(mcu_time_us_) * 1e-6;
  return std::chrono::duration<double>(Clock::now() - start_).count();
}

void FaultLayer::record(FaultEvent::Kind k, Direction d, uint64_t frame) {
  if (events_.size() < kMaxEvents) events_.push_back({k, d, frame, link_time_s()});
}

void FaultLayer::check_link_events() {
  if (spec_.disconnect_at_s < 0 && spec_.mcu_reset_at_s < 0) return;
  const double t = link_time_s();
  if (spec_.mcu_reset_at_s >= 0 && !reset_done_ && t >= spec_.mcu_reset_at_s) {
    reset_done_ = true;
    record(FaultEvent::Kind::kMcuReset, Direction::kUp, counters_.frames[0]);
    if (inner_->reset_mcu()) {
      ++counters_.mcu_resets;
      // Whatever was in flight belonged to the old MCU.
      for (auto& l : lanes_) {
        l.queue.clear();
        l.partial.clear();
      }
      ready_down_.clear();
    } else {
      ++counters_.mcu_resets_unsupported;
    }
  }
  if (spec_.disconnect_at_s >= 0 && !disconnect_done_ && t >= spec_.disconnect_at_s) {
    disconnect_done_ = true;
    disconnected_ = true;
    ++counters_.disconnects;
    record(FaultEvent::Kind::kDisconnect, Direction::kUp, counters_.frames[0]);
    for (auto& l : lanes_) {
      l.queue.clear();
      l.partial.clear();
      l.burst_left = 0;
    }
    ready_down_.clear();
  }
  if (disconnected_) {
    throw link::LinkError(link::LinkErrorKind::kDisconnected,
                          "link: device " + inner_->describe() +
                              " disconnected: injected fault disconnect-at:" +
                              fmt_s(spec_.disconnect_at_s) + " (link time " + fmt_s(t) + " s)");
  }
}

void FaultLayer::ingest(Direction d, const uint8_t* data, size_t n) {
  Lane& l = lane(d);
  const DirectionFaults& f = spec_.dir[static_cast<int>(d)];
  const bool bursts = f.burst_len > 0 && f.burst_p > 0.0;
  for (size_t i = 0; i < n; ++i) {
    uint8_t b = data[i];
    if (bursts) {
      if (l.burst_left == 0 && uniform(l) < f.burst_p) {
        l.burst_left = f.burst_len;
        ++counters_.bursts[static_cast<int>(d)];
      }
      if (l.burst_left > 0) {
        // Line noise: any value but the delimiter (a burst can swallow delimiters, so
        // frames merge, but it never invents one).
        b = static_cast<uint8_t>(1u + l.rng() % 255u);
        --l.burst_left;
        ++counters_.burst_bytes[static_cast<int>(d)];
        l.partial_hit_by_burst = true;
      }
    }
    if (b == 0x00) {
      frame_done(d);
      continue;
    }
    if (l.partial.size() >= kMaxPartial) {
      // Not a frame stream (no delimiter for 64 kB): passed on as is, unfaulted.
      l.queue.push_back({std::move(l.partial), std::max(Clock::now(), l.last_due)});
      l.partial.clear();
    }
    l.partial.push_back(b);
  }
}

void FaultLayer::frame_done(Direction d) {
  Lane& l = lane(d);
  const int di = static_cast<int>(d);
  const DirectionFaults& f = spec_.dir[di];
  const auto now = Clock::now();
  if (l.partial.empty()) {  // a bare delimiter: passed on, never faulted or counted
    l.queue.push_back({{0x00}, std::max(now, l.last_due)});
    return;
  }
  std::vector<uint8_t> frame;
  frame.swap(l.partial);
  frame.push_back(0x00);
  const bool hit_by_burst = l.partial_hit_by_burst;
  l.partial_hit_by_burst = false;
  const uint64_t index = counters_.frames[di]++;
  // A fixed number of draws per frame, whatever the spec: the same seed gives the same
  // decisions for frame k whichever faults are enabled.
  const double u_drop = uniform(l);
  const double u_corrupt = uniform(l);
  const double u_dup = uniform(l);
  const double u_delay = uniform(l);
  const uint64_t r_pos = l.rng();
  const uint64_t r_bit = l.rng();
  if (u_drop < f.drop) {
    ++counters_.dropped[di];
    record(FaultEvent::Kind::kDrop, d, index);
    return;
  }
  if (hit_by_burst) {
    ++counters_.frames_hit_by_burst[di];
    record(FaultEvent::Kind::kBurst, d, index);
  }
  if (u_corrupt < f.corrupt) {
    const size_t pos = static_cast<size_t>(r_pos % (frame.size() - 1));  // never the delimiter
    frame[pos] = static_cast<uint8_t>(frame[pos] ^ (1u << (r_bit % 8u)));
    ++counters_.corrupted[di];
    record(FaultEvent::Kind::kCorrupt, d, index);
  }
  double delay_us = f.delay_mean_us + f.delay_jitter_us * (2.0 * u_delay - 1.0);
  if (delay_us < 0.0) delay_us = 0.0;
  if (delay_us > 0.0) ++counters_.delayed[di];
  // A byte link keeps order: a frame is never due before the one ahead of it.
  const auto due = std::max(now + std::chrono::duration_cast<Clock::duration>(
                                      std::chrono::duration<double, std::micro>(delay_us)),
                            l.last_due);
  l.last_due = due;
  if (u_dup < f.dup) {
    ++counters_.duplicated[di];
    record(FaultEvent::Kind::kDup, d, index);
    l.queue.push_back({frame, due});
  }
  l.queue.push_back({std::move(frame), due});
}

void FaultLayer::pump() {
  Lane& up = lane(Direction::kUp);
  const auto now = Clock::now();
  while (!up.queue.empty() && up.queue.front().due <= now) {
    const Pending& p = up.queue.front();
    inner_->write(p.bytes.data(), p.bytes.size());
    up.queue.pop_front();
  }
  Lane& down = lane(Direction::kDown);
  while (!down.queue.empty() && down.queue.front().due <= now) {
    const Pending& p = down.queue.front();
    ready_down_.insert(ready_down_.end(), p.bytes.begin(), p.bytes.end());
    down.queue.pop_front();
  }
}

void FaultLayer::write(const uint8_t* data, size_t n) {
  check_link_events();
  stats_.bytes_written += n;
  ingest(Direction::kUp, data, n);
  pump();
}

size_t FaultLayer::read(uint8_t* out, size_t cap, std::chrono::microseconds timeout) {
  check_link_events();
  const auto deadline = Clock::now() + timeout;
  for (;;) {
    pump();
    if (!ready_down_.empty()) {
      const size_t n = std::min(cap, ready_down_.size());
      std::copy(ready_down_.begin(), ready_down_.begin() + static_cast<long>(n), out);
      ready_down_.erase(ready_down_.begin(), ready_down_.begin() + static_cast<long>(n));
      stats_.bytes_read += n;
      return n;
    }
    const auto now = Clock::now();
    if (now >= deadline && timeout.count() > 0) return 0;
    // Wait for bytes from the MCU, but not past the next held-back frame's due time.
    auto until = deadline;
    for (const Lane& l : lanes_) {
      if (!l.queue.empty()) until = std::min(until, l.queue.front().due);
    }
    const auto wait = std::chrono::duration_cast<std::chrono::microseconds>(until - now);
    uint8_t buf[512];
    const size_t got =
        inner_->read(buf, sizeof buf, wait.count() > 0 ? wait : std::chrono::microseconds(0));
    if (got > 0) ingest(Direction::kDown, buf, got);
    check_link_events();
    // An in-process MCU with a virtual clock answers synchronously: with nothing
    // held back, no bytes now means none before the deadline (no busy wait).
    if (got == 0 && inner_->has_virtual_clock() && lanes_[0].queue.empty() &&
        lanes_[1].queue.empty()) {
      pump();
      if (ready_down_.empty()) return 0;
    }
    if (timeout.count() <= 0) {  // a poll: one pass only
      pump();
      if (ready_down_.empty()) return 0;
    }
  }
}

std::string FaultLayer::describe() const {
  return inner_->describe() + " + faults(" + spec_.text + ", seed " + std::to_string(spec_.seed) +
         ")";
}

bool FaultLayer::reconnect(std::chrono::milliseconds timeout) {
  if (disconnected_) {
    disconnected_ = false;  // the "cable" is back
    ++stats_.reconnects;
    return true;
  }
  const bool ok = inner_->reconnect(timeout);
  if (ok) {
    for (auto& l : lanes_) {
      l.queue.clear();
      l.partial.clear();
    }
    ready_down_.clear();
    ++stats_.reconnects;
  }
  return ok;
}

void FaultLayer::set_mcu_time_us(uint64_t t_us) {
  mcu_time_us_ = t_us;
  mcu_time_set_ = true;
  inner_->set_mcu_time_us(t_us);
}

bool FaultLayer::has_virtual_clock() const {
  return inner_->has_virtual_clock();
}

bool FaultLayer::reset_mcu() {
  return inner_->reset_mcu();
}

std::unique_ptr<link::Transport> with_faults(std::unique_ptr<link::Transport> inner,
                                             const std::string& spec_text, uint64_t rig_seed) {
  FaultSpec spec = parse_fault_spec(spec_text);
  if (spec.empty()) return inner;
  if (!spec.seed_given) spec.seed = rig_seed;
  return std::make_unique<FaultLayer>(std::move(inner), spec);
}

}  // namespace nmpcm::faults
