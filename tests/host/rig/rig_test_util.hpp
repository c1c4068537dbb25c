// Shared helpers of the rig tests: small scenarios as JSON text (so the tests
// do not depend on the scenario files) and a scratch folder per test.
#pragma once

#include <gtest/gtest.h>

#include <filesystem>
#include <string>

namespace nmpcm::rig::test {

// A step scenario: from (0, 0, z0) to (x, y, z) at t = 0, truth state feedback,
// no noise. duration and seed as given.
inline std::string step_scenario(const std::string& name, double duration_s, double x, double y,
                                 double z, double z0 = 0.15, const std::string& extra = "") {
  return R"({"name": ")" + name + R"(", "description": "test step", "duration_s": )" +
         std::to_string(duration_s) +
         R"(, "physics_dt_s": 0.001, "control_period_s": 0.02, "seed": 7,
    "initial_state": {"position": [0, 0, )" +
         std::to_string(z0) + R"(]},
    "reference": {"type": "step", "at_s": 0, "position": [)" +
         std::to_string(x) + ", " + std::to_string(y) + ", " + std::to_string(z) + R"(], "yaw": 0},
    "estimator": "truth")" +
         extra + "}";
}

// Hover at (0, 0, 1) with IMU and flow noise on (the seed matters).
inline std::string hover_scenario(double duration_s) {
  return step_scenario(
      "test-hover", duration_s, 0, 0, 1, 1,
      R"(, "sensors": {"imu": {"accel_noise_density": 0.002, "gyro_noise_density": 0.0003},
                          "flow": {"noise_radps": 0.01}, "range": {"noise_m": 0.005}})");
}

// A fresh, empty folder under the test's temporary directory.
inline std::string scratch_dir(const std::string& name) {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  std::filesystem::path p =
      std::filesystem::temp_directory_path() /
      ("nmpcm_rig_" + std::string(info->test_suite_name()) + "_" + info->name() + "_" + name);
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  return p.string();
}

}  // namespace nmpcm::rig::test
