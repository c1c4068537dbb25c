// nmpcm-ekf-bench: the EKF's work per 50 Hz frame (predict, range and flow update, as
// App::estimate() runs them) with the flow and range delays Config can send, for counting
// instructions: the difference of two runs' totals is the cost of the extra frames
// ((total at 1100 frames - total at 100) / 1000), each run
//   valgrind --tool=callgrind --callgrind-out-file=/dev/null build/bin/nmpcm-ekf-bench 15 15 F
// Arguments: flow delay [ms], range delay [ms], frames. A hover at 1 m with a small range
// ripple, so every update is fused.
#include <cstdio>
#include <cstdlib>

#include "nmpcm/app/ekf.hpp"

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: %s FLOW_DELAY_MS RANGE_DELAY_MS FRAMES\n", argv[0]);
    return 2;
  }
  nmpcm::app::Ekf<float> ekf;
  nmpcm::app::Ekf<float>::Noise n = nmpcm::app::Ekf<float>::default_noise();
  n.flow_delay_s = static_cast<float>(std::atof(argv[1]) * 1e-3);
  n.range_delay_s = static_cast<float>(std::atof(argv[2]) * 1e-3);
  const int frames = std::atoi(argv[3]);
  ekf.set_noise(n);
  const float accel[3] = {0.0f, 0.0f, 9.8f}, gyro[3] = {0.0f, 0.0f, 0.0f};
  const float flow[2] = {0.01f, -0.01f};
  ekf.init(accel, 1.0f, true);
  double z_sum = 0;
  for (int k = 0; k < frames; ++k) {
    ekf.predict(accel, gyro, 0.02f);
    ekf.update_range(1.0f + 0.001f * static_cast<float>(k % 3));
    ekf.update_flow(flow, 1.0f);
    z_sum += static_cast<double>(ekf.state()[2]);
  }
  std::printf("frames %d, mean z %.4f m, rejected %u\n", frames, frames > 0 ? z_sum / frames : 0.0,
              static_cast<unsigned>(ekf.rejected()));
  return 0;
}
