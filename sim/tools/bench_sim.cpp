// Benchmark: physics steps per second of QuadPlant (step + full truth) with the
// sensor suite observing every step, as the rig drives them. Prints numbers.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "nmpcm/sim/quad_plant.hpp"
#include "nmpcm/sim/scenario.hpp"
#include "nmpcm/sim/sensors.hpp"

int main(int argc, char** argv) {
  using Clock = std::chrono::steady_clock;
  const char* name = argc > 1 ? argv[1] : "paper-step";
  const nmpcm::sim::Scenario sc = nmpcm::sim::load_scenario(name);
  nmpcm::sim::QuadPlant plant(nmpcm::sim::PlantConfig::from_scenario(sc));
  nmpcm::sim::SensorSuite sensors(sc.sensors, sc.seed, sc.faults);
  plant.reset(sc.initial_state, true);
  const long steps = std::lround(sc.duration_s / sc.physics_dt_s);
  const long per_frame = std::lround(sc.control_period_s / sc.physics_dt_s);
  const double w = plant.hover_speed_radps();
  nmpcm::sim::PlantTruth truth;
  nmpcm::protocol::SensorFrame frame{};
  const auto t0 = Clock::now();
  for (long k = 0; k < steps; ++k) {
    if (k % per_frame == 0) {
      plant.truth(&truth);
      sensors.sample(plant.time_s(), truth, &frame);
      // Climb with a slow yaw: the diagonal pair 0/1 a little faster than 2/3.
      const double cmd[4] = {w * 1.01, w * 1.01, w * 1.0095, w * 1.0095};
      plant.set_rotor_commands(cmd);
    }
    plant.step();
    plant.truth(&truth);
    sensors.observe(truth);
  }
  const double wall = std::chrono::duration<double>(Clock::now() - t0).count();
  std::printf("scenario %s: %ld physics steps (%.0f s simulated) in %.3f s wall\n", sc.name.c_str(),
              steps, sc.duration_s, wall);
  double x[12];
  plant.truth(x);
  std::printf("  final height %.2f m\n", x[2]);
  std::printf("  %.0f steps/s, %.2f us/step, %.0fx real time (physics + sensors only)\n",
              static_cast<double>(steps) / wall, 1e6 * wall / static_cast<double>(steps),
              sc.duration_s / wall);
  return 0;
}
