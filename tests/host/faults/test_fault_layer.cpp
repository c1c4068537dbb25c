// The fault layer on in-memory and pseudo-terminal links: what it injects is exactly what
// the protocol decoder on the other side sees (every altered frame rejected, none
// accepted with different content), drops and duplicates are the seed's, same seed same
// faults, delays keep order, disconnect and MCU reset happen at their time.
#include <gtest/gtest.h>

#include <cstdio>
#include <deque>
#include <map>
#include <set>
#include <thread>

#include "nmpcm/faults/fault_layer.hpp"
#include "nmpcm/faults/fault_report.hpp"
#include "nmpcm/link/process_transport.hpp"
#include "nmpcm/protocol/codec.hpp"

namespace nmpcm::faults {
namespace {

using namespace std::chrono_literals;
namespace proto = nmpcm::protocol;
using Bytes = std::vector<uint8_t>;

// An MCU made of two byte queues: what the rig writes lands in `to_mcu`; `from_mcu` is
// what the rig reads. Optional virtual clock, no reset.
class MemoryLink : public link::Transport {
 public:
  explicit MemoryLink(bool virtual_clock = false) : virtual_clock_(virtual_clock) {}
  void write(const uint8_t* d, size_t n) override { to_mcu.insert(to_mcu.end(), d, d + n); }
  size_t read(uint8_t* out, size_t cap, std::chrono::microseconds timeout) override {
    if (from_mcu.empty()) {
      std::this_thread::sleep_for(std::min(timeout, std::chrono::microseconds(2000)));
      return 0;
    }
    const size_t n = std::min(cap, from_mcu.size());
    for (size_t i = 0; i < n; ++i) {
      out[i] = from_mcu.front();
      from_mcu.pop_front();
    }
    return n;
  }
  std::string describe() const override { return "memory"; }
  bool has_virtual_clock() const override { return virtual_clock_; }
  Bytes to_mcu;
  std::deque<uint8_t> from_mcu;

 private:
  bool virtual_clock_;
};

uint64_t content_of(uint32_t id) {
  return 0x9E3779B97F4A7C15ull * (id + 1u);
}

Bytes ping_frame(uint32_t id) {
  proto::Ping p;
  p.ping_id = id;
  p.host_tx_us = content_of(id);
  Bytes out(proto::max_frame_size<proto::Ping>());
  out.resize(proto::encode_frame(p, static_cast<uint16_t>(id), out.data(), out.size()));
  return out;
}

// What a decoder made of a byte stream of ping_frame()s: ids accepted (in order), and
// whether any accepted frame differs from what was sent under that id.
struct Decoded {
  std::vector<uint32_t> ids;
  uint32_t wrong_content = 0;
  proto::DecoderStats stats{};
};

Decoded decode(const Bytes& stream) {
  Decoded r;
  proto::Decoder dec;
  dec.feed(stream.data(), stream.size(), [&](const proto::FrameView& f) {
    proto::Ping p;
    if (!proto::decode_payload(f, &p) || p.host_tx_us != content_of(p.ping_id) ||
        f.seq != static_cast<uint16_t>(p.ping_id)) {
      ++r.wrong_content;
      return;
    }
    r.ids.push_back(p.ping_id);
  });
  r.stats = dec.stats();
  return r;
}

std::vector<FaultEvent> events_of(const FaultLayer& l, FaultEvent::Kind k, Direction d) {
  std::vector<FaultEvent> out;
  for (const auto& e : l.events()) {
    if (e.kind == k && e.direction == d) out.push_back(e);
  }
  return out;
}

// Uplink: n frames written through the layer; returns what reached the MCU.
Bytes send_up(FaultLayer& layer, MemoryLink& mem, uint32_t n) {
  for (uint32_t i = 0; i < n; ++i) {
    const Bytes f = ping_frame(i);
    // Odd chunking: frames split across writes must be reassembled by the layer.
    const size_t half = f.size() / 3;
    layer.write(f.data(), half);
    layer.write(f.data() + half, f.size() - half);
  }
  layer.pump();
  return mem.to_mcu;
}

// Downlink: n frames queued at the MCU; returns what the rig read through the layer.
Bytes receive_down(FaultLayer& layer, MemoryLink& mem, uint32_t n) {
  for (uint32_t i = 0; i < n; ++i) {
    const Bytes f = ping_frame(i);
    mem.from_mcu.insert(mem.from_mcu.end(), f.begin(), f.end());
  }
  Bytes got;
  uint8_t buf[97];  // an odd size, so reads end mid-frame
  int idle = 0;
  while (idle < 3) {
    const size_t k = layer.read(buf, sizeof buf, 1ms);
    got.insert(got.end(), buf, buf + k);
    idle = k == 0 ? idle + 1 : 0;
  }
  return got;
}

// Every bit-flipped frame is rejected by the decoder; none is accepted with other
// content: injected == detected, 0 undetected. Both directions.
TEST(FaultLayer, EveryCorruptedFrameIsRejectedByTheDecoder) {
  constexpr uint32_t kN = 20000;
  for (Direction d : {Direction::kUp, Direction::kDown}) {
    auto mem_owned = std::make_unique<MemoryLink>();
    MemoryLink& mem = *mem_owned;
    FaultLayer layer(std::move(mem_owned), parse_fault_spec("corrupt:0.05,seed:11"));
    const Bytes stream =
        d == Direction::kUp ? send_up(layer, mem, kN) : receive_down(layer, mem, kN);
    const Decoded r = decode(stream);
    const FaultCounters& c = layer.counters();
    const int di = static_cast<int>(d);
    EXPECT_EQ(c.frames[di], kN);
    EXPECT_GT(c.corrupted[di], 800u);  // ~5 % of 20000
    EXPECT_LT(c.corrupted[di], 1200u);
    EXPECT_EQ(r.wrong_content, 0u);
    // Exactly the corrupted frames are missing.
    EXPECT_EQ(r.ids.size(), kN - c.corrupted[di]) << direction_name(d);
    std::set<uint32_t> corrupted_ids;
    for (const auto& e : events_of(layer, FaultEvent::Kind::kCorrupt, d)) {
      corrupted_ids.insert(static_cast<uint32_t>(e.frame_index));
    }
    EXPECT_EQ(corrupted_ids.size(), c.corrupted[di]);
    for (uint32_t id : r.ids) EXPECT_EQ(corrupted_ids.count(id), 0u) << id;
    // And the decoder counted them as drops (a flip that makes a 0x00 splits a frame
    // in two, so there can be more drops than corrupted frames, never fewer).
    EXPECT_GE(r.stats.dropped_total(), c.corrupted[di]);
    EXPECT_GT(r.stats.dropped_for(proto::DropReason::kBadCrc), c.corrupted[di] / 2);
    std::printf(
        "[ figures  ] %s: %u frames, %llu corrupted (injected), %zu accepted, %u decoder "
        "drops (bad_crc %u, bad_length %u, bad_cobs %u), 0 undetected\n",
        direction_name(d), kN, static_cast<unsigned long long>(c.corrupted[di]), r.ids.size(),
        r.stats.dropped_total(), r.stats.dropped_for(proto::DropReason::kBadCrc),
        r.stats.dropped_for(proto::DropReason::kBadLength),
        r.stats.dropped_for(proto::DropReason::kBadCobs));
  }
}

// Bursts of line noise (which can swallow delimiters and merge frames): every frame the
// layer altered is rejected, every other frame arrives intact.
TEST(FaultLayer, BurstsAreRejectedAndUntouchedFramesSurvive) {
  constexpr uint32_t kN = 20000;
  auto mem_owned = std::make_unique<MemoryLink>();
  MemoryLink& mem = *mem_owned;
  FaultLayer layer(std::move(mem_owned), parse_fault_spec("down.burst:12@0.0005,seed:5"));
  const Decoded r = decode(receive_down(layer, mem, kN));
  const FaultCounters& c = layer.counters();
  EXPECT_GT(c.bursts[1], 100u);
  EXPECT_GE(c.burst_bytes[1], c.bursts[1]);
  EXPECT_EQ(r.wrong_content, 0u);
  // The layer frames after the noise (merged frames count once).
  EXPECT_EQ(r.ids.size(), c.frames[1] - c.frames_hit_by_burst[1]);
  std::printf(
      "[ figures  ] bursts: %u frames sent, %llu bursts (%llu bytes), %llu frames hit, "
      "%zu accepted intact, %u decoder drops, 0 undetected\n",
      kN, static_cast<unsigned long long>(c.bursts[1]),
      static_cast<unsigned long long>(c.burst_bytes[1]),
      static_cast<unsigned long long>(c.frames_hit_by_burst[1]), r.ids.size(),
      r.stats.dropped_total());
  EXPECT_EQ(c.bursts[0], 0u);  // "down." only
  EXPECT_EQ(c.frames[0], 0u);
}

// Drops and duplicates: the frames missing / doubled at the receiver are exactly the ones
// the layer's events name, and their number is the counters'.
TEST(FaultLayer, DropAndDupCountsMatchTheSeedsInjections) {
  constexpr uint32_t kN = 5000;
  for (Direction d : {Direction::kUp, Direction::kDown}) {
    auto mem_owned = std::make_unique<MemoryLink>();
    MemoryLink& mem = *mem_owned;
    FaultLayer layer(std::move(mem_owned), parse_fault_spec("drop:0.1,dup:0.05,seed:99"));
    const Bytes stream =
        d == Direction::kUp ? send_up(layer, mem, kN) : receive_down(layer, mem, kN);
    const Decoded r = decode(stream);
    const int di = static_cast<int>(d);
    const FaultCounters& c = layer.counters();
    EXPECT_EQ(r.wrong_content, 0u);
    EXPECT_EQ(r.stats.dropped_total(), 0u);
    EXPECT_EQ(r.ids.size(), kN - c.dropped[di] + c.duplicated[di]);
    std::map<uint32_t, int> seen;
    for (uint32_t id : r.ids) ++seen[id];
    std::set<uint32_t> dropped, duped;
    for (const auto& e : events_of(layer, FaultEvent::Kind::kDrop, d)) {
      dropped.insert(static_cast<uint32_t>(e.frame_index));
    }
    for (const auto& e : events_of(layer, FaultEvent::Kind::kDup, d)) {
      duped.insert(static_cast<uint32_t>(e.frame_index));
    }
    EXPECT_EQ(dropped.size(), c.dropped[di]);
    EXPECT_EQ(duped.size(), c.duplicated[di]);
    EXPECT_GT(c.dropped[di], 400u);
    EXPECT_GT(c.duplicated[di], 150u);
    for (uint32_t id = 0; id < kN; ++id) {
      const int want = dropped.count(id) ? 0 : duped.count(id) ? 2 : 1;
      ASSERT_EQ(seen[id], want) << "frame " << id;
    }
    // Order is kept (a duplicate follows its original).
    EXPECT_TRUE(std::is_sorted(r.ids.begin(), r.ids.end()));
    // The report's numbers are the counters.
    const nlohmann::json j = fault_report_json(layer);
    EXPECT_EQ(j[direction_name(d)]["dropped"].get<uint64_t>(), c.dropped[di]);
    EXPECT_EQ(j[direction_name(d)]["duplicated"].get<uint64_t>(), c.duplicated[di]);
    EXPECT_EQ(j[direction_name(d)]["frames"].get<uint64_t>(), uint64_t{kN});
    EXPECT_EQ(j["seed"].get<uint64_t>(), 99u);
    EXPECT_EQ(j["spec"].get<std::string>(), "drop:0.1,dup:0.05,seed:99");
  }
}

std::vector<std::pair<int, uint64_t>> fault_trace(const std::string& spec) {
  auto mem_owned = std::make_unique<MemoryLink>();
  MemoryLink& mem = *mem_owned;
  FaultLayer layer(std::move(mem_owned), parse_fault_spec(spec));
  send_up(layer, mem, 3000);
  receive_down(layer, mem, 3000);
  std::vector<std::pair<int, uint64_t>> trace;
  for (const auto& e : layer.events()) {
    trace.emplace_back(static_cast<int>(e.kind) * 2 + static_cast<int>(e.direction), e.frame_index);
  }
  return trace;
}

TEST(FaultLayer, SameSeedSameFaultsOtherSeedOtherFaults) {
  const std::string base = "drop:0.02,corrupt:0.01,dup:0.01,burst:4@0.0002";
  const auto a = fault_trace(base + ",seed:1");
  const auto b = fault_trace(base + ",seed:1");
  const auto c = fault_trace(base + ",seed:2");
  EXPECT_GT(a.size(), 100u);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
  // The two directions draw from their own generators: uplink faults do not depend on
  // whether the downlink has any.
  auto up_only = [](const std::vector<std::pair<int, uint64_t>>& t) {
    std::vector<std::pair<int, uint64_t>> u;
    for (const auto& e : t) {
      if (e.first % 2 == 0) u.push_back(e);
    }
    return u;
  };
  const auto d = fault_trace("up.drop:0.02,up.corrupt:0.01,up.dup:0.01,up.burst:4@0.0002,seed:1");
  EXPECT_EQ(up_only(a), d);
}

// delay:MEAN±JITTER holds frames back by that long (wall clock) and keeps their order.
TEST(FaultLayer, DelayHoldsFramesBackAndKeepsOrder) {
  auto mem_owned = std::make_unique<MemoryLink>();
  MemoryLink& mem = *mem_owned;
  FaultLayer layer(std::move(mem_owned), parse_fault_spec("up.delay:20000\xC2\xB1"
                                                          "5000,seed:3"));
  const auto t0 = std::chrono::steady_clock::now();
  for (uint32_t i = 0; i < 50; ++i) {
    const Bytes f = ping_frame(i);
    layer.write(f.data(), f.size());
  }
  // Nothing is due before 15 ms (checked only if the writes themselves were quicker, so
  // a stalled machine cannot fail it).
  if (std::chrono::steady_clock::now() - t0 < 14ms) {
    EXPECT_TRUE(mem.to_mcu.empty());
  }
  uint8_t buf[8];
  Decoded r;
  const auto deadline = t0 + 5s;
  while (r.ids.size() < 50 && std::chrono::steady_clock::now() < deadline) {
    layer.read(buf, sizeof buf, 1ms);
    r = decode(mem.to_mcu);
  }
  EXPECT_GE(std::chrono::steady_clock::now() - t0, 15ms);
  ASSERT_EQ(r.ids.size(), 50u);
  EXPECT_TRUE(std::is_sorted(r.ids.begin(), r.ids.end()));
  EXPECT_EQ(layer.counters().delayed[0], 50u);
}

// disconnect-at on the MCU's virtual clock: the link fails at that time with a clear
// message, reconnect() brings it back.
TEST(FaultLayer, DisconnectAtItsTimeThenReconnect) {
  auto mem_owned = std::make_unique<MemoryLink>(/*virtual_clock=*/true);
  MemoryLink& mem = *mem_owned;
  FaultLayer layer(std::move(mem_owned), parse_fault_spec("disconnect-at:5.0"));
  const Bytes f = ping_frame(1);
  layer.set_mcu_time_us(4'999'000);
  layer.write(f.data(), f.size());
  EXPECT_EQ(mem.to_mcu.size(), f.size());
  layer.set_mcu_time_us(5'000'000);
  try {
    layer.write(f.data(), f.size());
    FAIL() << "no disconnect at 5 s";
  } catch (const link::LinkError& e) {
    EXPECT_EQ(e.kind(), link::LinkErrorKind::kDisconnected);
    EXPECT_NE(std::string(e.what()).find("disconnect-at:5.000"), std::string::npos) << e.what();
  }
  uint8_t buf[4];
  EXPECT_THROW(layer.read(buf, sizeof buf, 1ms), link::LinkError);
  EXPECT_EQ(layer.counters().disconnects, 1u);
  EXPECT_TRUE(layer.reconnect(100ms));
  layer.write(f.data(), f.size());
  EXPECT_EQ(mem.to_mcu.size(), 2 * f.size());
  EXPECT_EQ(layer.counters().disconnects, 1u);  // once only
}

TEST(FaultLayer, McuResetOnALinkThatCannotIsCountedAsUnsupported) {
  auto mem_owned = std::make_unique<MemoryLink>(true);
  FaultLayer layer(std::move(mem_owned), parse_fault_spec("mcu-reset-at:1"));
  layer.set_mcu_time_us(1'500'000);
  uint8_t buf[4];
  layer.read(buf, sizeof buf, 0us);
  EXPECT_EQ(layer.counters().mcu_resets, 0u);
  EXPECT_EQ(layer.counters().mcu_resets_unsupported, 1u);
}

std::vector<uint8_t> read_some(link::Transport& t, size_t want, std::chrono::milliseconds timeout) {
  std::vector<uint8_t> got;
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (got.size() < want && std::chrono::steady_clock::now() < deadline) {
    uint8_t buf[256];
    const size_t n = t.read(buf, sizeof buf, 10ms);
    got.insert(got.end(), buf, buf + n);
  }
  return got;
}

// mcu-reset-at on a pty link (wall-clock link time): the firmware process is restarted
// (new pid, new pty) and the link works on.
TEST(FaultLayer, McuResetRestartsTheFirmwareProcessOnAPty) {
  link::LinkOptions opt;
  opt.firmware_host_exe = "/bin/cat";
  auto inner = link::open_transport("pty", opt);
  auto* pty = static_cast<link::PtyTransport*>(inner.get());
  const pid_t before = pty->process().pid();
  FaultLayer layer(std::move(inner), parse_fault_spec("mcu-reset-at:0.4"));
  const Bytes f = ping_frame(3);
  layer.write(f.data(), f.size());
  EXPECT_EQ(read_some(layer, f.size(), 2000ms), f);
  EXPECT_EQ(layer.counters().mcu_resets, 0u);
  while (layer.link_time_s() < 0.41) std::this_thread::sleep_for(10ms);
  uint8_t buf[8];
  layer.read(buf, sizeof buf, 0us);  // the reset happens here
  EXPECT_EQ(layer.counters().mcu_resets, 1u);
  const pid_t after = pty->process().pid();
  EXPECT_NE(after, before);
  EXPECT_GT(after, 0);
  EXPECT_NE(::kill(before, 0), 0);  // the old one is gone
  layer.write(f.data(), f.size());
  EXPECT_EQ(read_some(layer, f.size(), 2000ms), f);
}

// Both directions over a real pty loopback: frames go up through the fault layer, come
// back from /bin/cat and go down through it again. The decoder accepts only intact
// frames, and exactly those no fault touched on either way.
TEST(FaultLayer, BothDirectionsOverAPtyLoopback) {
  link::LinkOptions opt;
  opt.firmware_host_exe = "/bin/cat";
  FaultLayer layer(link::open_transport("pty", opt),
                   parse_fault_spec("drop:0.03,corrupt:0.03,dup:0.02,seed:21"));
  constexpr uint32_t kN = 2000;
  Bytes got;
  for (uint32_t i = 0; i < kN; ++i) {
    const Bytes f = ping_frame(i);
    layer.write(f.data(), f.size());
    if (i % 16 == 15) {
      const Bytes some = read_some(layer, 1, 5ms);
      got.insert(got.end(), some.begin(), some.end());
    }
  }
  for (int idle = 0; idle < 5;) {
    const Bytes some = read_some(layer, 1, 20ms);
    got.insert(got.end(), some.begin(), some.end());
    idle = some.empty() ? idle + 1 : 0;
  }
  const Decoded r = decode(got);
  const FaultCounters& c = layer.counters();
  EXPECT_EQ(r.wrong_content, 0u);
  EXPECT_EQ(c.frames[0], kN);
  for (int d = 0; d < 2; ++d) {
    EXPECT_GT(c.dropped[d], 0u);
    EXPECT_GT(c.corrupted[d], 0u);
    EXPECT_GT(c.duplicated[d], 0u);
  }
  // Frames that reach the downlink intact: each decoded copy is one the downlink passed
  // unaltered.
  const uint64_t down_intact = c.frames[1] - c.dropped[1] - c.corrupted[1] + c.duplicated[1];
  EXPECT_LE(r.ids.size(), down_intact);
  // Upper bound from the uplink: a frame altered or dropped going up never comes back.
  EXPECT_LE(r.ids.size(), (kN - c.dropped[0] - c.corrupted[0] + c.duplicated[0]) * 2);
  EXPECT_GT(r.ids.size(), kN * 8 / 10);
}

}  // namespace
}  // namespace nmpcm::faults
