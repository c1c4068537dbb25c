// QuadPlant: hover, rotor geometry and signs checked from first principles,
// agreement with the controller's model, motor lag, disturbances, determinism.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <sys/stat.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "nmpcm/core/mixer.hpp"
#include "nmpcm/core/quad_model.hpp"
#include "nmpcm/core/quad_params.hpp"
#include "nmpcm/sim/quad_plant.hpp"

#include <mujoco/mujoco.h>

namespace {

using nmpcm::core::QuadParams;
using nmpcm::sim::PlantConfig;
using nmpcm::sim::PlantTruth;
using nmpcm::sim::QuadPlant;

constexpr double kDt = 0.001;

void state_at(double x[12], double px, double py, double pz) {
  for (int i = 0; i < 12; ++i) x[i] = 0;
  x[0] = px;
  x[1] = py;
  x[2] = pz;
}

// Body angular acceleration over one physics step from rest, by finite difference.
void angular_accel(QuadPlant& plant, const double w_cmd[4], double alpha[3]) {
  double x0[12];
  state_at(x0, 0, 0, 2);
  plant.reset(x0, true);
  plant.set_rotor_commands(w_cmd);
  PlantTruth a, b;
  plant.truth(&a);
  plant.step();
  plant.truth(&b);
  for (int k = 0; k < 3; ++k) alpha[k] = (b.omega_B_radps[k] - a.omega_B_radps[k]) / kDt;
}

TEST(QuadPlant, HoverAtKtW2EqualsMgOver4HoldsPositionFor2s) {
  QuadPlant plant;
  const QuadParams p;
  const double w = plant.hover_speed_radps();
  EXPECT_NEAR(4 * p.kt_N_per_radps2 * w * w, p.mass_kg * p.gravity_mps2, 1e-9);
  double x0[12];
  state_at(x0, 1.0, -2.0, 3.0);
  plant.reset(x0, true);
  const double cmd[4] = {w, w, w, w};
  plant.set_rotor_commands(cmd);
  plant.step_until(2.0);
  EXPECT_EQ(plant.steps(), 2000);
  EXPECT_NEAR(plant.time_s(), 2.0, 1e-9);
  double x[12];
  plant.truth(x);
  EXPECT_NEAR(x[0], 1.0, 1e-6);
  EXPECT_NEAR(x[1], -2.0, 1e-6);
  EXPECT_NEAR(x[2], 3.0, 1e-6);
  for (int i = 3; i < 12; ++i) EXPECT_NEAR(x[i], 0.0, 1e-6) << "state " << i;
}

TEST(QuadPlant, ThrustActsAlongBodyZ) {
  // 10 % above hover, rolled by +0.3 rad: a_W = R e3 T / m - g e3 with body z
  // in world = (0, -sin phi, cos phi) for a roll about +x.
  QuadPlant plant;
  const QuadParams p;
  const double w = plant.hover_speed_radps() * std::sqrt(1.1);
  double x0[12];
  state_at(x0, 0, 0, 5);
  const double phi = 0.3;
  x0[3] = phi;
  plant.reset(x0, false);
  const double cmd[4] = {w, w, w, w};
  plant.set_rotor_commands(cmd);
  PlantTruth t;
  plant.truth(&t);
  const double a_thrust = 1.1 * p.gravity_mps2;
  EXPECT_NEAR(t.accel_W_mps2[0], 0.0, 1e-9);
  EXPECT_NEAR(t.accel_W_mps2[1], -std::sin(phi) * a_thrust, 1e-9);
  EXPECT_NEAR(t.accel_W_mps2[2], std::cos(phi) * a_thrust - p.gravity_mps2, 1e-9);
  // Specific force: the thrust alone, on body z, for the current command (not one step stale).
  EXPECT_NEAR(t.specific_force_B_mps2[0], 0.0, 1e-9);
  EXPECT_NEAR(t.specific_force_B_mps2[1], 0.0, 1e-9);
  EXPECT_NEAR(t.specific_force_B_mps2[2], a_thrust, 1e-9);
  // And it climbs: after 1 s, z ~ 5 + 0.5 a t^2.
  double x[12];
  plant.step_until(1.0);
  plant.truth(x);
  EXPECT_GT(x[2], 5.0);
  EXPECT_LT(x[1], -0.5 * std::sin(phi) * a_thrust * 0.9);
}

TEST(QuadPlant, OneRotorUpGivesTauEqualsJAlphaAboutThePredictedAxis) {
  // Rotor positions written out from the layout's description (front = +x,
  // left = +y), not from the kRotorX/kRotorY tables under test.
  const QuadParams p;
  const double d = p.arm_m / std::sqrt(2.0);
  const double pos[4][2] = {{+d, -d}, {-d, +d}, {+d, +d}, {-d, -d}};  // FR, RL, FL, RR
  const double spin_reaction[4] = {+1, +1, -1, -1};  // 0, 1 spin clockwise seen from above
  QuadPlant plant;
  const double w0 = plant.hover_speed_radps();
  const double w1 = w0 + 40.0;
  const double dF = p.kt_N_per_radps2 * (w1 * w1 - w0 * w0);
  const double dQ = p.kd_Nm_per_radps2 * (w1 * w1 - w0 * w0);
  const double J[3] = {p.ixx_kgm2, p.iyy_kgm2, p.izz_kgm2};
  for (int i = 0; i < 4; ++i) {
    double cmd[4] = {w0, w0, w0, w0};
    cmd[i] = w1;
    double alpha[3];
    angular_accel(plant, cmd, alpha);
    // tau = r x (0, 0, dF) + (0, 0, reaction) = (y dF, -x dF, +-dQ).
    const double tau[3] = {pos[i][1] * dF, -pos[i][0] * dF, spin_reaction[i] * dQ};
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(alpha[k], tau[k] / J[k], 1e-6 * std::fabs(tau[k] / J[k]) + 1e-9)
          << "rotor " << i << " axis " << k;
      EXPECT_GT(std::fabs(alpha[k]), 0.1) << "rotor " << i << " axis " << k;
    }
  }
  // Concrete signs for the front-right rotor: the right side goes up (roll < 0
  // about +x), the nose goes up (pitch < 0 about +y), and it yaws left (> 0).
  double cmd[4] = {w1, w0, w0, w0};
  double alpha[3];
  angular_accel(plant, cmd, alpha);
  EXPECT_LT(alpha[0], 0);
  EXPECT_LT(alpha[1], 0);
  EXPECT_GT(alpha[2], 0);
}

TEST(QuadPlant, YawReactionSignMatchesTheMixer) {
  // A pure positive yaw torque from the controller's mixer must turn the plant
  // counter-clockwise seen from above (+z), with no roll/pitch and psidd = U4 / Izz.
  const QuadParams p;
  const nmpcm::core::Mixer<double> mixer(p);
  const double u[4] = {p.mass_kg * p.gravity_mps2, 0, 0, 0.05};
  double w[4];
  ASSERT_EQ(mixer.mix(u, w), nmpcm::core::MixStatus::kOk);
  EXPECT_GT(w[0], w[2]);  // the clockwise pair speeds up
  QuadPlant plant;
  double alpha[3];
  angular_accel(plant, w, alpha);
  EXPECT_NEAR(alpha[2], 0.05 / p.izz_kgm2, 1e-6);
  EXPECT_NEAR(alpha[0], 0, 1e-9);
  EXPECT_NEAR(alpha[1], 0, 1e-9);
}

TEST(QuadPlant, AgreesWithTheControllersModelAtRandomStates) {
  // Translational acceleration and (at zero body rate) angular acceleration of
  // the plant against QuadModel::f with U = unmix(rotor speeds).
  const QuadParams p;
  const nmpcm::core::Mixer<double> mixer(p);
  const nmpcm::core::QuadModel<double> model;
  QuadPlant plant;
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> ang(-0.6, 0.6), spd(250.0, 700.0);
  for (int trial = 0; trial < 20; ++trial) {
    double x0[12] = {0, 0, 3, ang(rng), ang(rng), 3 * ang(rng), 0.5, -0.2, 0.1, 0, 0, 0};
    plant.reset(x0, false);
    double w[4];
    for (double& wi : w) wi = spd(rng);
    plant.set_rotor_commands(w);
    PlantTruth a, b;
    plant.truth(&a);
    double u[4], xdot[12];
    mixer.unmix(w, u);
    model.f(a.x, u, xdot);
    for (int k = 0; k < 3; ++k)
      EXPECT_NEAR(a.accel_W_mps2[k], xdot[nmpcm::core::kVx + k], 1e-9) << "trial " << trial;
    plant.step();
    plant.truth(&b);
    // At zero rate, Euler accelerations = body accelerations mapped by the Euler kinematics;
    // compare the body-rate change with J^-1 tau from the model's torque inputs.
    const double alpha_expected[3] = {u[1] / p.ixx_kgm2, u[2] / p.iyy_kgm2, u[3] / p.izz_kgm2};
    for (int k = 0; k < 3; ++k)
      EXPECT_NEAR((b.omega_B_radps[k] - a.omega_B_radps[k]) / kDt, alpha_expected[k],
                  1e-6 * std::fabs(alpha_expected[k]) + 1e-6)
          << "trial " << trial << " axis " << k;
  }
}

TEST(QuadPlant, MotorLagStepResponseIsExponential) {
  PlantConfig cfg;
  cfg.motor.time_constant_s = 0.05;
  QuadPlant plant(cfg);
  double x0[12];
  state_at(x0, 0, 0, 10);
  plant.reset(x0, false);
  EXPECT_EQ(plant.rotor_speeds_radps()[0], 0.0);
  const double target = 600;
  const double cmd[4] = {target, target, target, target};
  plant.set_rotor_commands(cmd);
  EXPECT_EQ(plant.rotor_speeds_radps()[0], 0.0);  // lag: nothing happens before a step
  for (int n = 1; n <= 300; ++n) {
    plant.step();
    const double expected = target * (1 - std::exp(-n * kDt / 0.05));
    ASSERT_NEAR(plant.rotor_speeds_radps()[1], expected, 1e-9) << "step " << n;
  }
  // One time constant: 63.2 %.
  PlantConfig cfg2 = cfg;
  QuadPlant p2(cfg2);
  p2.reset(x0, false);
  p2.set_rotor_commands(cmd);
  p2.step_until(0.05);
  EXPECT_NEAR(p2.rotor_speeds_radps()[2] / target, 1 - std::exp(-1.0), 1e-9);
}

TEST(QuadPlant, IdealMotorsAndSaturation) {
  PlantConfig cfg;
  cfg.motor.min_radps = 50;
  cfg.motor.max_radps = 900;
  QuadPlant plant(cfg);
  const double cmd[4] = {2000, -5, 400, std::nan("")};
  plant.set_rotor_commands(cmd);
  EXPECT_EQ(plant.rotor_speeds_radps()[0], 900);
  EXPECT_EQ(plant.rotor_speeds_radps()[1], 50);
  EXPECT_EQ(plant.rotor_speeds_radps()[2], 400);
  EXPECT_EQ(plant.rotor_speeds_radps()[3], 50);  // NaN -> safe command 0, then the floor
}

TEST(QuadPlant, MassMismatchWindAndWeakRotor) {
  const QuadParams p;
  double x0[12];
  state_at(x0, 0, 0, 10);
  {
    PlantConfig cfg;
    cfg.disturbances.mass_scale = 1.25;
    QuadPlant plant(cfg);
    EXPECT_NEAR(plant.plant_mass_kg(), 1.25 * p.mass_kg, 1e-12);
    plant.reset(x0, true);  // hover speed of the nominal model
    PlantTruth t;
    plant.truth(&t);
    EXPECT_NEAR(t.accel_W_mps2[2], p.gravity_mps2 / 1.25 - p.gravity_mps2, 1e-9);
  }
  {
    PlantConfig cfg;
    cfg.disturbances.wind_W_N[0] = 2.11;
    cfg.disturbances.gusts.push_back({0.5, 0.2, {0, -4.22, 0}});
    QuadPlant plant(cfg);
    plant.reset(x0, true);
    PlantTruth t;
    plant.truth(&t);
    EXPECT_NEAR(t.accel_W_mps2[0], 1.0, 1e-9);
    EXPECT_NEAR(t.accel_W_mps2[1], 0.0, 1e-9);
    plant.step_until(0.6);
    plant.truth(&t);
    EXPECT_NEAR(t.accel_W_mps2[1], -2.0, 1e-9);
    plant.step_until(0.8);
    plant.truth(&t);
    EXPECT_NEAR(t.accel_W_mps2[1], 0.0, 1e-9);
  }
  {
    PlantConfig cfg;
    cfg.disturbances.weak_rotor_index = 2;  // front-left at half thrust
    cfg.disturbances.weak_rotor_thrust_scale = 0.5;
    QuadPlant plant(cfg);
    const double w = plant.hover_speed_radps();
    const double cmd[4] = {w, w, w, w};
    double alpha[3];
    angular_accel(plant, cmd, alpha);
    EXPECT_LT(alpha[0], 0);  // the left side drops (roll < 0 about +x)
    EXPECT_GT(alpha[1], 0);  // the nose drops (pitch > 0 about +y)
    EXPECT_GT(alpha[2], 0);  // less clockwise-pair-opposing drag from rotor 2: yaw > 0
    const double d = p.arm_m / std::sqrt(2.0);
    const double dF = -0.5 * p.kt_N_per_radps2 * w * w;
    EXPECT_NEAR(alpha[0], d * dF / p.ixx_kgm2, 1e-6);
    EXPECT_NEAR(alpha[1], -d * dF / p.iyy_kgm2, 1e-6);
  }
}

TEST(QuadPlant, ScheduledRotorFaultAndRuntimeThrustScale) {
  const QuadParams p;
  PlantConfig cfg;
  nmpcm::sim::Fault f;
  f.target = nmpcm::sim::FaultTarget::kRotor;
  f.kind = nmpcm::sim::FaultKind::kThrustLoss;
  f.rotor = 1;
  f.value = 0;  // rotor 1 (rear-left) lost at 0.1 s
  f.start_s = 0.1;
  cfg.faults.push_back(f);
  QuadPlant plant(cfg);
  double x0[12];
  state_at(x0, 0, 0, 10);
  plant.reset(x0, true);
  PlantTruth t;
  plant.truth(&t);
  EXPECT_NEAR(t.accel_W_mps2[2], 0, 1e-9);
  plant.step_until(0.1);
  plant.truth(&t);
  // Three rotors left: 3/4 of the hover thrust.
  EXPECT_NEAR(t.accel_W_mps2[2], -0.25 * p.gravity_mps2, 1e-6);
  // Run-time API on top: rotor 0 at half thrust as well.
  plant.set_rotor_thrust_scale(0, 0.5);
  plant.truth(&t);
  EXPECT_NEAR(t.accel_W_mps2[2], -0.375 * p.gravity_mps2, 1e-3);
  EXPECT_THROW(plant.set_rotor_thrust_scale(4, 1.0), nmpcm::sim::SimError);
}

// 3000 steps under random rotor commands with motor lag and wind: the state and specific force
// of every step into out. The model of model_path (empty: the default).
void random_command_run(std::vector<double>* out, const std::string& model_path = "") {
  PlantConfig cfg;
  cfg.model_path = model_path;
  cfg.motor.time_constant_s = 0.03;
  cfg.disturbances.wind_W_N[1] = 0.7;
  QuadPlant plant(cfg);
  double x0[12] = {0, 0, 1, 0.05, -0.02, 0.3, 0, 0, 0, 0.1, 0, -0.1};
  plant.reset(x0, true);
  std::mt19937_64 rng(42);
  std::uniform_real_distribution<double> dw(-30, 30);
  const double w0 = plant.hover_speed_radps();
  for (int k = 0; k < 3000; ++k) {
    if (k % 20 == 0) {
      double cmd[4];
      for (double& c : cmd) c = w0 + dw(rng);
      plant.set_rotor_commands(cmd);
    }
    plant.step();
    PlantTruth t;
    plant.truth(&t);
    out->insert(out->end(), t.x, t.x + 12);
    out->insert(out->end(), t.specific_force_B_mps2, t.specific_force_B_mps2 + 3);
  }
}

TEST(QuadPlant, TwoRunsAreBitIdentical) {
  std::vector<double> a, b;
  random_command_run(&a);
  random_command_run(&b);
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(0, std::memcmp(a.data(), b.data(), a.size() * sizeof(double)));
}

TEST(QuadPlant, APreloadedModelIsCopiedUntilItsFileChanges) {
  // A copy of the model, loaded from its XML; then preloaded and the file overwritten with
  // garbage of the same size and modification time: a plant of that file is the preloaded
  // copy (it builds, and flies bit for bit as the XML did). Once the file's time changes, a
  // plant reads the file again (and fails on the garbage).
  const std::string path = testing::TempDir() + "preloaded_quadrotor.xml";
  std::filesystem::copy_file(nmpcm::sim::default_model_path(), path,
                             std::filesystem::copy_options::overwrite_existing);
  std::vector<double> from_xml, from_copy;
  random_command_run(&from_xml, path);
  ASSERT_TRUE(nmpcm::sim::preload_model(path));
  struct stat st;
  ASSERT_EQ(0, stat(path.c_str(), &st));
  {
    std::ofstream f(path, std::ios::binary | std::ios::trunc);
    f << std::string(static_cast<size_t>(st.st_size), 'x');
  }
  const struct timespec times[2] = {st.st_atim, st.st_mtim};
  ASSERT_EQ(0, utimensat(AT_FDCWD, path.c_str(), times, 0));
  random_command_run(&from_copy, path);
  ASSERT_EQ(from_xml.size(), from_copy.size());
  EXPECT_EQ(0, std::memcmp(from_xml.data(), from_copy.data(), from_xml.size() * sizeof(double)));
  const struct timespec later[2] = {st.st_atim, {st.st_mtim.tv_sec + 1, st.st_mtim.tv_nsec}};
  ASSERT_EQ(0, utimensat(AT_FDCWD, path.c_str(), later, 0));
  PlantConfig cfg;
  cfg.model_path = path;
  EXPECT_THROW(QuadPlant{cfg}, nmpcm::sim::SimError);
  std::filesystem::remove(path);
}

TEST(QuadPlant, ReadingTruthDoesNotChangeTheTrajectory) {
  // truth() recomputes MuJoCo's acceleration stage; how often the rig calls it
  // must not matter to the physics.
  auto run = [](bool read_every_step) {
    QuadPlant plant;
    double x0[12] = {0, 0, 1, 0.1, 0.05, 0, 0.2, 0, 0, 0.3, -0.2, 0.1};
    plant.reset(x0, true);
    const double w = plant.hover_speed_radps();
    const double cmd[4] = {w + 5, w - 3, w + 1, w};
    plant.set_rotor_commands(cmd);
    PlantTruth t;
    for (int k = 0; k < 1000; ++k) {
      plant.step();
      if (read_every_step) plant.truth(&t);
    }
    plant.truth(&t);
    return std::vector<double>(t.x, t.x + 12);
  };
  const auto a = run(true), b = run(false);
  EXPECT_EQ(0, std::memcmp(a.data(), b.data(), a.size() * sizeof(double)));
}

TEST(QuadPlant, MotorsOffLandsOnTheGround) {
  // Failsafe (all rotors stopped) at 1 m: the vehicle falls and rests on the
  // ground plane on its hub (half height 0.025 m), level; the IMU reads +g.
  QuadPlant plant;
  double x0[12];
  state_at(x0, 0.5, -0.5, 1.0);
  plant.reset(x0, false);
  plant.step_until(0.3);
  double x[12];
  plant.truth(x);
  EXPECT_NEAR(x[2], 1.0 - 0.5 * 9.8 * 0.09, 1e-2);  // free fall before the impact
  plant.step_until(3.0);
  PlantTruth t;
  plant.truth(&t);
  EXPECT_NEAR(t.x[2], 0.025, 0.01);
  EXPECT_NEAR(t.x[0], 0.5, 0.05);
  EXPECT_NEAR(t.x[1], -0.5, 0.05);
  for (int i = 3; i < 5; ++i) EXPECT_NEAR(t.x[i], 0.0, 0.02) << i;
  for (int i = 6; i < 12; ++i) EXPECT_NEAR(t.x[i], 0.0, 0.02) << i;
  EXPECT_NEAR(t.specific_force_B_mps2[2], 9.8, 0.2);
}

TEST(QuadPlant, ATumblingCrashStaysWithinTheContactBuffers) {
  // The model's njmax / nconmax are sized for one vehicle on a plane (sim/models/quadrotor.xml):
  // rotors off, thrown at the ground tilted, spinning and moving, the hub and arms hit it with
  // up to 8 contacts. Past the buffers MuJoCo would warn and drop contacts (and the vehicle
  // would sink into the floor).
  for (int k = 0; k < 6; ++k) {
    QuadPlant plant;
    double x0[12];
    state_at(x0, 0, 0, 0.2 + 0.1 * k);
    x0[3] = 0.4 * k - 1.0;   // roll
    x0[4] = 0.9 - 0.3 * k;   // pitch
    x0[6] = 0.5 * (k % 3);   // forward
    x0[8] = -1.0 * (k % 4);  // down
    x0[9] = 3.0 - k;         // roll rate
    x0[11] = 2.0 * (k % 2);  // yaw rate
    plant.reset(x0, false);
    testing::internal::CaptureStderr();
    plant.step_until(2.0);
    const std::string warnings = testing::internal::GetCapturedStderr();
    EXPECT_EQ(warnings.find("MuJoCo warning"), std::string::npos) << k << ": " << warnings;
    PlantTruth t;
    plant.truth(&t);
    EXPECT_GT(t.x[2], 0.0) << k << ": resting on the ground, not in it";
    EXPECT_LT(t.x[2], 0.2) << k;
  }
}

TEST(QuadPlant, BadModelPathIsAClearError) {
  PlantConfig cfg;
  cfg.model_path = "/nonexistent/quad.xml";
  try {
    QuadPlant plant(cfg);
    FAIL() << "no exception";
  } catch (const nmpcm::sim::SimError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/quad.xml"), std::string::npos);
  }
}

TEST(QuadPlant, MujocoErrorsThrowInsteadOfWaitingOnStdin) {
  QuadPlant plant;  // installs the handlers
  EXPECT_THROW(mju_error("test error"), nmpcm::sim::SimError);
}

}  // namespace
