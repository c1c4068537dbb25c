// nmpcm-app-bench: the App's control tick on the host, per controller. Flies the
// paper's step (0, 0, 0.15) -> (5, 5, 5) m on the core's model (RK4, double) through an
// EmulatedMcu with real-clock cycles and prints the MotorCommand's solve_us (controller +
// mixer) and QP iterations: p50 / p99 / max. Host figures only (x86-64, float); the
// Cortex-M7 figures come from scripts/bench_m7.sh.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include "nmpcm/boards/host/emulated_mcu.hpp"
#include "nmpcm/core/integrator.hpp"
#include "nmpcm/core/mixer.hpp"
#include "nmpcm/core/quad_model.hpp"
#include "nmpcm/protocol/codec.hpp"

namespace {

using nmpcm::boards::host::CycleSource;
using nmpcm::boards::host::EmulatedMcu;
namespace protocol = nmpcm::protocol;
namespace core = nmpcm::core;

template <class Msg>
void send(EmulatedMcu& mcu, const Msg& m) {
  uint8_t buf[protocol::max_frame_size<Msg>()];
  const size_t n = protocol::encode_frame(m, 0, buf, sizeof(buf));
  mcu.receive(buf, n);
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const size_t i = static_cast<size_t>(std::lround(p * static_cast<double>(v.size() - 1)));
  return v[i];
}

struct Result {
  std::vector<double> solve_us;
  std::vector<double> qp_iterations;
  double final_err_m = 0.0;
};

Result run(protocol::ControllerKind kind, int horizon, float ts_s, double seconds) {
  EmulatedMcu mcu(1, CycleSource::kRealClock);
  protocol::Config c{};
  c.config_id = 1;
  c.arm = 1;
  c.controller = static_cast<uint8_t>(kind);
  c.horizon = static_cast<uint8_t>(horizon);
  c.ts_s = ts_s;
  c.sensor_timeout_ms = static_cast<uint16_t>(std::lround(ts_s * 2500.0f));
  send(mcu, c);
  core::QuadModel<double> plant;
  const core::Mixer<double> mixer;
  double x[12] = {0.0, 0.0, 0.15};
  const float ref[3] = {5.0f, 5.0f, 5.0f};
  protocol::Decoder dec;
  Result r;
  const uint64_t tick_us = static_cast<uint64_t>(std::lround(ts_s * 1e6));
  const int ticks = static_cast<int>(seconds / static_cast<double>(ts_s));
  for (int k = 0; k < ticks; ++k) {
    mcu.set_time_us(tick_us * static_cast<uint64_t>(k));
    protocol::SensorFrame f{};
    f.sensor_seq = static_cast<uint32_t>(k);
    f.sim_time_us = tick_us * static_cast<uint64_t>(k);
    f.valid = protocol::kValidTruth;
    for (int i = 0; i < 12; ++i) f.truth_state[i] = static_cast<float>(x[i]);
    for (int i = 0; i < 3; ++i) f.ref_pos_W_m[i] = ref[i];
    send(mcu, f);
    uint8_t out[1024];
    const size_t n = mcu.transmit(out, sizeof(out));
    double w[4] = {0, 0, 0, 0};
    dec.feed(out, n, [&](const protocol::FrameView& fv) {
      protocol::MotorCommand m{};
      if (!protocol::decode_payload(fv, &m)) return;
      r.solve_us.push_back(m.solve_us);
      r.qp_iterations.push_back(m.qp_iterations);
      for (int i = 0; i < 4; ++i) w[i] = m.rotor_radps[i];
    });
    double u[4];
    mixer.unmix(w, u);
    double xn[12];
    core::Rk4<core::QuadModel<double>, 8>::integrate(plant, x, u, static_cast<double>(ts_s), xn);
    for (int i = 0; i < 12; ++i) x[i] = xn[i];
    if (x[2] < 0.0) x[2] = 0.0;
  }
  r.final_err_m = std::sqrt(std::pow(x[0] - ref[0], 2) + std::pow(x[1] - ref[1], 2) +
                            std::pow(x[2] - ref[2], 2));
  return r;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App cli{"The App's control tick on the host: solve_us and QP iterations per controller"};
  double seconds = 20.0;
  cli.add_option("--seconds", seconds, "simulated flight per controller")
      ->check(CLI::PositiveNumber);
  CLI11_PARSE(cli, argc, argv);
  struct Case {
    const char* name;
    protocol::ControllerKind kind;
    int horizon;
    float ts_s;
  };
  const Case cases[] = {
      {"pid", protocol::ControllerKind::kPid, 10, 0.02f},
      {"nmpc-pid N=10", protocol::ControllerKind::kNmpcPid, 10, 0.02f},
      {"nmpc-pid N=20", protocol::ControllerKind::kNmpcPid, 20, 0.02f},
      {"nmpc-full N=10", protocol::ControllerKind::kNmpcFull, 10, 0.02f},
      {"nmpc-full N=20", protocol::ControllerKind::kNmpcFull, 20, 0.02f},
  };
  std::printf("%-24s %8s %8s %8s %6s %6s %6s %10s\n", "controller", "us p50", "us p99", "us max",
              "qp p50", "qp p99", "qp max", "final err");
  for (const Case& c : cases) {
    const Result r = run(c.kind, c.horizon, c.ts_s, seconds);
    std::printf("%-24s %8.1f %8.1f %8.1f %6.0f %6.0f %6.0f %8.3f m\n", c.name,
                percentile(r.solve_us, 0.5), percentile(r.solve_us, 0.99),
                percentile(r.solve_us, 1.0), percentile(r.qp_iterations, 0.5),
                percentile(r.qp_iterations, 0.99), percentile(r.qp_iterations, 1.0), r.final_err_m);
  }
  return 0;
}
