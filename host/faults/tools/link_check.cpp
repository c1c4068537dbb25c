// nmpcm-link-check: is the MCU there, and how good is the link? Opens a link like the rig
// (--mcu pty|qemu|serial:PATH), optionally through the fault layer (--fault), does the
// Hello/HelloAck handshake, sends --count Pings at --interval-us and prints the round-trip
// percentiles, the MCU clock offset and drift (link::estimate_clock), what the decoder
// dropped and what the fault layer injected.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <optional>
#include <thread>

#include "nmpcm/faults/fault_layer.hpp"
#include "nmpcm/link/clock_sync.hpp"
#include "nmpcm/link/transport.hpp"
#include "nmpcm/protocol/codec.hpp"

namespace {

namespace proto = nmpcm::protocol;
namespace link = nmpcm::link;
using Clock = std::chrono::steady_clock;

uint64_t now_us(Clock::time_point t0) {
  return static_cast<uint64_t>(
      std::chrono::duration_cast<std::chrono::microseconds>(Clock::now() - t0).count());
}

template <class Msg>
void send(link::Transport& t, const Msg& m, uint16_t* seq) {
  uint8_t buf[proto::kMaxFrameBytes];
  const size_t n = proto::encode_frame(m, (*seq)++, buf, sizeof buf);
  t.write(buf, n);
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const size_t i = static_cast<size_t>(p * static_cast<double>(v.size() - 1) + 0.5);
  return v[std::min(i, v.size() - 1)];
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"nmpcm-link-check: handshake and Ping/Pong round trips over an MCU link"};
  std::string mcu = "pty";
  std::string fault;
  uint64_t seed = 1;
  int count = 1000;
  int interval_us = 1000;
  int timeout_ms = 200;
  link::LinkOptions opt;
  app.add_option("--mcu", mcu, "pty | qemu | serial:PATH")->capture_default_str();
  app.add_option("--firmware-exe", opt.firmware_host_exe, "pty: the nmpcm-mcu-host executable");
  app.add_option("--qemu-image", opt.qemu_image, "qemu: the Cortex-M7 image (.elf)");
  app.add_option("--baud", opt.baud, "serial: line speed")->capture_default_str();
  app.add_option("--fault", fault, nmpcm::faults::fault_spec_help());
  app.add_option("--seed", seed, "fault layer seed (unless the spec has seed:N)")
      ->capture_default_str();
  app.add_option("--count", count, "Pings to send")
      ->capture_default_str()
      ->check(CLI::Range(1, 10000000));
  app.add_option("--interval-us", interval_us, "time between Pings")
      ->capture_default_str()
      ->check(CLI::Range(0, 10000000));
  app.add_option("--timeout-ms", timeout_ms, "wait for each Pong")
      ->capture_default_str()
      ->check(CLI::Range(1, 600000));
  CLI11_PARSE(app, argc, argv);

  try {
    std::unique_ptr<link::Transport> t =
        nmpcm::faults::with_faults(link::open_transport(mcu, opt), fault, seed);
    auto* layer = dynamic_cast<nmpcm::faults::FaultLayer*>(t.get());
    std::printf("link: %s\n", t->describe().c_str());
    const auto t0 = Clock::now();
    proto::Decoder dec;
    uint16_t seq = 0;
    std::optional<proto::HelloAck> ack;
    std::vector<link::PingSample> samples;
    std::vector<double> rtt_us;
    uint32_t pending_id = 0;
    uint64_t pending_tx = 0;
    bool pending = false;
    auto pump = [&](std::chrono::microseconds wait) {
      uint8_t buf[512];
      const size_t n = t->read(buf, sizeof buf, wait);
      const uint64_t rx = now_us(t0);
      dec.feed(buf, n, [&](const proto::FrameView& f) {
        proto::HelloAck a;
        proto::Pong p;
        if (proto::decode_payload(f, &a)) {
          ack = a;
        } else if (proto::decode_payload(f, &p) && pending && p.ping_id == pending_id) {
          pending = false;
          samples.push_back({pending_tx, p.mcu_rx_us, p.mcu_tx_us, rx});
          rtt_us.push_back(static_cast<double>(rx - pending_tx));
        }
      });
    };
    // Handshake: resend Hello (QEMU drops bytes until it notices the pty is open).
    const auto hs_deadline = Clock::now() + std::chrono::seconds(15);
    while (!ack && Clock::now() < hs_deadline) {
      proto::Hello h;
      h.protocol_version = proto::kProtocolVersion;
      h.schema_hash = proto::kSchemaHash;
      h.host_nonce = 0x4C4B0000u + seq;
      send(*t, h, &seq);
      const auto until = Clock::now() + std::chrono::milliseconds(250);
      while (!ack && Clock::now() < until) pump(std::chrono::milliseconds(10));
    }
    if (!ack) {
      std::fprintf(stderr, "nmpcm-link-check: no HelloAck within 15 s on %s\n",
                   t->describe().c_str());
      return 1;
    }
    char build[25] = {};
    std::copy(ack->build_id, ack->build_id + 24, build);
    std::printf("handshake: %.1f ms, board %u, build %s, boot %u, schema %s\n",
                static_cast<double>(now_us(t0)) / 1000.0, ack->board, build, ack->boot_counter,
                ack->schema_hash == proto::kSchemaHash ? "match" : "MISMATCH");
    if (ack->schema_hash != proto::kSchemaHash) return 1;
    int lost = 0;
    for (int i = 0; i < count; ++i) {
      const auto next = Clock::now() + std::chrono::microseconds(interval_us);
      proto::Ping p;
      p.ping_id = static_cast<uint32_t>(i + 1);
      p.host_tx_us = now_us(t0);
      pending_id = p.ping_id;
      pending_tx = p.host_tx_us;
      pending = true;
      send(*t, p, &seq);
      const auto until = Clock::now() + std::chrono::milliseconds(timeout_ms);
      while (pending && Clock::now() < until) pump(std::chrono::milliseconds(5));
      if (pending) ++lost;
      pending = false;
      std::this_thread::sleep_until(next);
    }
    std::printf("pings: %d sent, %zu answered, %d timed out\n", count, rtt_us.size(), lost);
    std::printf("rtt_us: p50 %.0f  p99 %.0f  max %.0f\n", percentile(rtt_us, 0.5),
                percentile(rtt_us, 0.99),
                rtt_us.empty() ? 0.0 : *std::max_element(rtt_us.begin(), rtt_us.end()));
    const link::ClockEstimate est = link::estimate_clock(samples);
    if (est.valid) {
      std::printf(
          "clock: MCU - host offset %.1f us at host %.0f us, drift %.2f ppm, min rtt %.0f us (%zu "
          "samples fitted)\n",
          est.offset_us, est.ref_host_us, est.drift_ppm, est.min_rtt_us, est.samples_used);
    }
    const proto::DecoderStats& s = dec.stats();
    std::printf("decoder: %u frames ok, %u dropped (", s.frames_ok, s.dropped_total());
    for (size_t r = 0; r < static_cast<size_t>(proto::DropReason::kCount); ++r) {
      std::printf("%s%s %u", r ? ", " : "",
                  proto::drop_reason_name(static_cast<proto::DropReason>(r)), s.dropped[r]);
    }
    std::printf(")\n");
    if (layer != nullptr) {
      const auto& c = layer->counters();
      for (int d = 0; d < nmpcm::faults::kDirections; ++d) {
        std::printf(
            "faults %s: %llu frames, %llu dropped, %llu corrupted, %llu duplicated, %llu delayed, "
            "%llu bursts (%llu frames hit)\n",
            nmpcm::faults::direction_name(static_cast<nmpcm::faults::Direction>(d)),
            static_cast<unsigned long long>(c.frames[d]),
            static_cast<unsigned long long>(c.dropped[d]),
            static_cast<unsigned long long>(c.corrupted[d]),
            static_cast<unsigned long long>(c.duplicated[d]),
            static_cast<unsigned long long>(c.delayed[d]),
            static_cast<unsigned long long>(c.bursts[d]),
            static_cast<unsigned long long>(c.frames_hit_by_burst[d]));
      }
    }
    return 0;
  } catch (const link::LinkError& e) {
    std::fprintf(stderr, "nmpcm-link-check: %s\n", e.what());
    return 1;
  } catch (const nmpcm::faults::FaultSpecError& e) {
    std::fprintf(stderr, "nmpcm-link-check: %s\n", e.what());
    return 2;
  }
}
