// The quadrotor plant: MuJoCo rigid body (free joint) with the paper's rotor
// model applied as forces each physics step, a first-order motor lag with
// saturation, disturbances and actuator faults. Ground truth only: sensor
// models live in sensors.hpp. Host only.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "nmpcm/core/quad_params.hpp"
#include "nmpcm/sim/scenario.hpp"

namespace nmpcm::sim {

// Thrown when the MuJoCo model cannot be loaded or MuJoCo reports an error.
class SimError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Everything the sensor models may read from the physics at one instant.
struct PlantTruth {
  double t_s = 0;
  double x[12] = {};  // state layout of quad_params.hpp (Euler rates, world velocity)
  double quat_WB[4] = {1, 0, 0, 0};              // body -> world rotation (w, x, y, z)
  double R_WB[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};  // same, row-major 3 x 3
  double omega_B_radps[3] = {};                  // body angular rate (FLU)
  double vel_B_mps[3] = {};                      // velocity in the body frame
  double specific_force_B_mps2[3] = {};          // R^T (a_W - g_W): hover reads +g on body z
  double accel_W_mps2[3] = {};                   // linear acceleration, world
  double rotor_radps[4] = {};                    // actual rotor speeds after the motor model
};

// Plant configuration (defaults: the paper's quadrotor, ideal motors, 1 kHz).
struct PlantConfig {
  core::QuadParams params;  // nominal parameters (mass/inertia scaled by disturbances)
  MotorSettings motor;
  Disturbances disturbances;
  std::vector<Fault> faults;  // only FaultTarget::kRotor entries are used here
  double physics_dt_s = 0.001;
  std::string model_path;  // empty: default_model_path()

  // The plant part of a scenario.
  static PlantConfig from_scenario(const Scenario& s);
};

// Path of sim/models/quadrotor.xml ($NMPCM_SIM_MODEL overrides).
std::string default_model_path();

// Parses and compiles the MJCF model at path once for this process: every later QuadPlant of the
// same file (same path, size and modification time) copies the compiled model (mj_copyModel)
// instead of parsing and compiling the XML again, in this process and in the processes forked
// from it (a campaign's runs). False, and nothing kept, when the model does not load.
bool preload_model(const std::string& path = default_model_path());

// Converts a body->world quaternion (w, x, y, z) to ZYX Euler [phi theta psi].
void quat_to_euler_zyx(double euler_rad[3], const double quat_WB[4]);
// Inverse of quat_to_euler_zyx.
void euler_zyx_to_quat(double quat_WB[4], const double euler_rad[3]);
// Euler rates [phid thetad psid] from body angular rate at attitude euler_rad.
void body_rate_to_euler_rate(double euler_rate_radps[3], const double euler_rad[3],
                             const double omega_B_radps[3]);
// Body angular rate from Euler rates (inverse of the above).
void euler_rate_to_body_rate(double omega_B_radps[3], const double euler_rad[3],
                             const double euler_rate_radps[3]);

class QuadPlant {
 public:
  // Loads the MJCF model and applies the configuration; throws SimError.
  explicit QuadPlant(const PlantConfig& config = PlantConfig());
  ~QuadPlant();
  QuadPlant(const QuadPlant&) = delete;
  QuadPlant& operator=(const QuadPlant&) = delete;

  // Sets the state (layout of quad_params.hpp), time 0, rotors at the hover
  // speed of the nominal model if hover_rotors, else stopped; commands likewise.
  void reset(const double x0[12], bool hover_rotors = true);
  // New rotor speed commands [rad/s]; pass through the motor model (lag, saturation).
  void set_rotor_commands(const double rotor_radps[4]);
  // One physics step of config().physics_dt_s.
  void step();
  // Steps until time_s() >= t_s (at least zero steps).
  void step_until(double t_s);
  double time_s() const;
  // Ground-truth state (layout of quad_params.hpp).
  void truth(double x[12]) const;
  // Full truth including specific force, body rates and rotor speeds.
  void truth(PlantTruth* out) const;
  // Actual rotor speeds after the motor model [rad/s] (4).
  const double* rotor_speeds_radps() const;
  // Actuator fault API (the rig may call it besides the scheduled faults):
  // rotor i produces scale * its nominal thrust and drag from now on.
  void set_rotor_thrust_scale(int rotor, double scale);
  // Extra world-frame force on the centre of mass, added to wind and gusts.
  void set_external_force(const double force_W_N[3]);
  // Analytic per-rotor hover speed of the nominal model [rad/s].
  double hover_speed_radps() const;
  // Mass and inertia the plant really has (after mass/inertia scaling).
  double plant_mass_kg() const;
  void plant_inertia_kgm2(double diag[3]) const;
  const PlantConfig& config() const;
  // Number of physics steps since reset().
  long long steps() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace nmpcm::sim
