// QuadPlant: MuJoCo rigid body + the paper's rotor model applied as forces.
#include "nmpcm/sim/quad_plant.hpp"

#include <mujoco/mujoco.h>
#include <sys/stat.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <mutex>

#include "mujoco_util.hpp"

namespace nmpcm::sim {
namespace {

// MuJoCo's default error handler prints and then waits on stdin before
// exiting, which hangs a headless run; ours reports and throws instead.
void mujoco_error_handler(const char* msg) {
  throw SimError(std::string("MuJoCo error: ") + msg);
}
void mujoco_warning_handler(const char* msg) {
  std::fprintf(stderr, "MuJoCo warning: %s\n", msg);
}

// The model of preload_model(), and the identity of its file when it was loaded.
struct PreloadedModel {
  std::mutex mu;
  std::string path;
  off_t size = 0;
  struct timespec mtime {};
  mjModel* m = nullptr;
};
PreloadedModel& preloaded() {
  static PreloadedModel p;  // never freed: processes forked from this one use it
  return p;
}

bool file_identity(const std::string& path, off_t& size, struct timespec& mtime) {
  struct stat st;
  if (stat(path.c_str(), &st) != 0) return false;
  size = st.st_size;
  mtime = st.st_mtim;
  return true;
}

// A copy of the preloaded model when it is of this file as it is now, else nullptr.
mjModel* copy_preloaded(const std::string& path) {
  PreloadedModel& p = preloaded();
  std::lock_guard<std::mutex> lock(p.mu);
  off_t size = 0;
  struct timespec mtime {};
  if (!p.m || p.path != path || !file_identity(path, size, mtime) || size != p.size ||
      mtime.tv_sec != p.mtime.tv_sec || mtime.tv_nsec != p.mtime.tv_nsec)
    return nullptr;
  return mj_copyModel(nullptr, p.m);
}

}  // namespace

bool preload_model(const std::string& path) {
  detail::install_mujoco_handlers();
  PreloadedModel& p = preloaded();
  std::lock_guard<std::mutex> lock(p.mu);
  if (p.m) mj_deleteModel(p.m);
  p.m = nullptr;
  if (!file_identity(path, p.size, p.mtime)) return false;
  char err[1000] = "";
  try {
    p.m = mj_loadXML(path.c_str(), nullptr, err, sizeof(err));
  } catch (const SimError&) {
    p.m = nullptr;  // a QuadPlant of this file reports the error itself
  }
  p.path = path;
  return p.m != nullptr;
}

void detail::install_mujoco_handlers() {
  static std::once_flag once;
  std::call_once(once, [] {
    mju_user_error = mujoco_error_handler;
    mju_user_warning = mujoco_warning_handler;
  });
}

std::string default_model_path() {
  if (const char* env = std::getenv("NMPCM_SIM_MODEL"); env && *env) return env;
  return NMPCM_SIM_MODEL_PATH;
}

void quat_to_euler_zyx(double e[3], const double q[4]) {
  const double w = q[0], x = q[1], y = q[2], z = q[3];
  e[0] = std::atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y));
  e[1] = std::asin(std::clamp(2.0 * (w * y - z * x), -1.0, 1.0));
  e[2] = std::atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z));
}

void euler_zyx_to_quat(double q[4], const double e[3]) {
  const double cr = std::cos(0.5 * e[0]), sr = std::sin(0.5 * e[0]);
  const double cp = std::cos(0.5 * e[1]), sp = std::sin(0.5 * e[1]);
  const double cy = std::cos(0.5 * e[2]), sy = std::sin(0.5 * e[2]);
  q[0] = cr * cp * cy + sr * sp * sy;
  q[1] = sr * cp * cy - cr * sp * sy;
  q[2] = cr * sp * cy + sr * cp * sy;
  q[3] = cr * cp * sy - sr * sp * cy;
}

void body_rate_to_euler_rate(double ed[3], const double e[3], const double w[3]) {
  const double sphi = std::sin(e[0]), cphi = std::cos(e[0]);
  const double ctheta = std::cos(e[1]), ttheta = std::tan(e[1]);
  const double a = w[1] * sphi + w[2] * cphi;
  ed[0] = w[0] + a * ttheta;
  ed[1] = w[1] * cphi - w[2] * sphi;
  ed[2] = a / ctheta;
}

void euler_rate_to_body_rate(double w[3], const double e[3], const double ed[3]) {
  const double sphi = std::sin(e[0]), cphi = std::cos(e[0]);
  const double stheta = std::sin(e[1]), ctheta = std::cos(e[1]);
  w[0] = ed[0] - stheta * ed[2];
  w[1] = cphi * ed[1] + sphi * ctheta * ed[2];
  w[2] = -sphi * ed[1] + cphi * ctheta * ed[2];
}

PlantConfig PlantConfig::from_scenario(const Scenario& s) {
  PlantConfig c;
  c.motor = s.motor;
  c.disturbances = s.disturbances;
  for (const Fault& f : s.faults)
    if (f.target == FaultTarget::kRotor) c.faults.push_back(f);
  c.physics_dt_s = s.physics_dt_s;
  return c;
}

struct QuadPlant::Impl {
  PlantConfig cfg;
  mjModel* m = nullptr;
  mjData* d = nullptr;
  int body = -1;
  int accel_adr = -1, gyro_adr = -1;  // sensordata addresses
  double cmd_radps[4] = {};
  double w_radps[4] = {};
  double runtime_scale[4] = {1, 1, 1, 1};
  double ext_force_W_N[3] = {};
  long long steps = 0;

  ~Impl() {
    if (d) mj_deleteData(d);
    if (m) mj_deleteModel(m);
  }

  // Thrust (and drag) scale of rotor i at time t: weak rotor, run-time API, scheduled faults.
  double rotor_scale(int i, double t) const {
    double s = runtime_scale[i];
    if (cfg.disturbances.weak_rotor_index == i) s *= cfg.disturbances.weak_rotor_thrust_scale;
    for (const Fault& f : cfg.faults)
      if (f.target == FaultTarget::kRotor && f.kind == FaultKind::kThrustLoss && f.rotor == i &&
          f.active(t))
        s *= f.value;
    return s;
  }

  // Rotor forces/torques (body frame) plus disturbances (world frame) into
  // xfrc_applied, which MuJoCo applies at the body's centre of mass. Uses the
  // orientation in d->xmat, so the position stage must be current.
  void apply_forces() {
    const core::QuadParams& p = cfg.params;
    const double t = d->time;
    const double r = p.arm_m / std::sqrt(2.0);
    double f_B[3] = {0, 0, 0}, tau_B[3] = {0, 0, 0};
    for (int i = 0; i < core::kRotorCount; ++i) {
      const double s = rotor_scale(i, t);
      const double w2 = w_radps[i] * w_radps[i];
      const double thrust = s * p.kt_N_per_radps2 * w2;
      f_B[2] += thrust;
      // r_i x (0, 0, thrust) with r_i = (x_i, y_i, 0) * arm / sqrt(2).
      tau_B[0] += core::kRotorY[i] * r * thrust;
      tau_B[1] += -core::kRotorX[i] * r * thrust;
      tau_B[2] += core::kRotorYaw[i] * s * p.kd_Nm_per_radps2 * w2;
    }
    const double* R = d->xmat + 9 * body;  // body -> world, row-major
    double* xfrc = d->xfrc_applied + 6 * body;
    for (int row = 0; row < 3; ++row) {
      xfrc[row] = R[3 * row + 0] * f_B[0] + R[3 * row + 1] * f_B[1] + R[3 * row + 2] * f_B[2];
      xfrc[3 + row] =
          R[3 * row + 0] * tau_B[0] + R[3 * row + 1] * tau_B[1] + R[3 * row + 2] * tau_B[2];
      xfrc[row] += cfg.disturbances.wind_W_N[row] + ext_force_W_N[row];
    }
    for (const Gust& g : cfg.disturbances.gusts)
      if (t >= g.t_s && t < g.t_s + g.duration_s)
        for (int k = 0; k < 3; ++k) xfrc[k] += g.force_W_N[k];
  }

  // Collision detection costs more than the rest of a step, and only matters
  // near the ground: it runs only while some geom of the vehicle could touch
  // the plane z = 0 within the next steps (centre below reach + margin). Above
  // that there can be no contact, so the physics is the same either way.
  double contact_gate_m = 0;
  void gate_contacts() {
    if (d->qpos[2] < contact_gate_m)
      m->opt.disableflags &= ~mjDSBL_CONTACT;
    else
      m->opt.disableflags |= mjDSBL_CONTACT;
  }

  // Exact discretisation of the first-order lag over one step.
  void motor_update(double dt) {
    const double tau = cfg.motor.time_constant_s;
    const double a = tau > 0 ? std::exp(-dt / tau) : 0.0;
    for (int i = 0; i < 4; ++i) w_radps[i] = cmd_radps[i] + (w_radps[i] - cmd_radps[i]) * a;
  }
};

QuadPlant::QuadPlant(const PlantConfig& config) : impl_(std::make_unique<Impl>()) {
  detail::install_mujoco_handlers();
  Impl& s = *impl_;
  s.cfg = config;
  if (!(config.physics_dt_s > 0 && config.physics_dt_s <= 0.01))
    throw SimError("QuadPlant: physics_dt_s must be in (0, 0.01] s");
  if (!(config.motor.max_radps > config.motor.min_radps && config.motor.min_radps >= 0))
    throw SimError("QuadPlant: motor speed limits must satisfy 0 <= min_radps < max_radps");
  const std::string path = config.model_path.empty() ? default_model_path() : config.model_path;
  char err[1000] = "";
  s.m = copy_preloaded(path);
  if (!s.m) s.m = mj_loadXML(path.c_str(), nullptr, err, sizeof(err));
  if (!s.m) throw SimError("QuadPlant: cannot load MuJoCo model " + path + ": " + err);
  s.body = mj_name2id(s.m, mjOBJ_BODY, "quad");
  const int accel = mj_name2id(s.m, mjOBJ_SENSOR, "imu_accel");
  const int gyro = mj_name2id(s.m, mjOBJ_SENSOR, "imu_gyro");
  if (s.body < 0 || accel < 0 || gyro < 0 || s.m->nq != 7)
    throw SimError("QuadPlant: model " + path +
                   " needs body 'quad' on a free joint and sensors imu_accel, imu_gyro");
  s.accel_adr = s.m->sensor_adr[accel];
  s.gyro_adr = s.m->sensor_adr[gyro];
  const core::QuadParams& p = config.params;
  s.m->opt.timestep = config.physics_dt_s;
  s.m->opt.gravity[0] = 0;
  s.m->opt.gravity[1] = 0;
  s.m->opt.gravity[2] = -p.gravity_mps2;
  s.m->body_mass[s.body] = p.mass_kg * config.disturbances.mass_scale;
  s.m->body_inertia[3 * s.body + 0] = p.ixx_kgm2 * config.disturbances.inertia_scale;
  s.m->body_inertia[3 * s.body + 1] = p.iyy_kgm2 * config.disturbances.inertia_scale;
  s.m->body_inertia[3 * s.body + 2] = p.izz_kgm2 * config.disturbances.inertia_scale;
  // Farthest point of the vehicle's geoms from its origin, plus 0.3 m of travel.
  double reach = 0;
  for (int g = 0; g < s.m->ngeom; ++g) {
    if (s.m->geom_bodyid[g] != s.body) continue;
    const double* gp = s.m->geom_pos + 3 * g;
    reach = std::max(
        reach, std::sqrt(gp[0] * gp[0] + gp[1] * gp[1] + gp[2] * gp[2]) + s.m->geom_rbound[g]);
  }
  s.contact_gate_m = reach + 0.3;
  s.d = mj_makeData(s.m);
  mj_setConst(s.m, s.d);
  const double x0[12] = {0, 0, 0.15, 0, 0, 0, 0, 0, 0, 0, 0, 0};
  reset(x0, false);
}

QuadPlant::~QuadPlant() = default;

void QuadPlant::reset(const double x0[12], bool hover_rotors) {
  Impl& s = *impl_;
  mj_resetData(s.m, s.d);
  double* qpos = s.d->qpos;
  double* qvel = s.d->qvel;
  for (int k = 0; k < 3; ++k) qpos[k] = x0[core::kX + k];
  euler_zyx_to_quat(qpos + 3, x0 + core::kPhi);
  for (int k = 0; k < 3; ++k) qvel[k] = x0[core::kVx + k];  // free joint: world linear velocity
  euler_rate_to_body_rate(qvel + 3, x0 + core::kPhi, x0 + core::kPhiDot);  // body angular velocity
  const double w = hover_rotors ? hover_speed_radps() : 0.0;
  for (int i = 0; i < 4; ++i) {
    s.cmd_radps[i] = std::clamp(w, s.cfg.motor.min_radps, s.cfg.motor.max_radps);
    s.w_radps[i] = s.cmd_radps[i];
    s.runtime_scale[i] = 1;
  }
  for (double& f : s.ext_force_W_N) f = 0;
  s.steps = 0;
  s.gate_contacts();
  mj_forward(s.m, s.d);  // position stage for apply_forces
  s.apply_forces();
  mj_forward(s.m, s.d);
}

void QuadPlant::set_rotor_commands(const double rotor_radps[4]) {
  Impl& s = *impl_;
  for (int i = 0; i < 4; ++i) {
    // A non-finite command would poison the physics: treat it as the safe command (0).
    const double c = std::isfinite(rotor_radps[i]) ? rotor_radps[i] : 0.0;
    s.cmd_radps[i] = std::clamp(c, s.cfg.motor.min_radps, s.cfg.motor.max_radps);
    if (!(s.cfg.motor.time_constant_s > 0)) s.w_radps[i] = s.cmd_radps[i];
  }
}

void QuadPlant::step() {
  Impl& s = *impl_;
  // The rotor speeds at t act over [t, t + dt]; mj_step2 after mj_step1 is
  // MuJoCo's split step, so forces set here see the current orientation.
  s.apply_forces();
  mj_step2(s.m, s.d);
  s.motor_update(s.cfg.physics_dt_s);
  s.gate_contacts();
  mj_step1(s.m, s.d);
  ++s.steps;
}

void QuadPlant::step_until(double t_s) {
  // Half a step of slack so accumulated rounding of time never adds a step.
  while (impl_->d->time < t_s - 0.5 * impl_->cfg.physics_dt_s) step();
}

double QuadPlant::time_s() const {
  return impl_->d->time;
}

void QuadPlant::truth(double x[12]) const {
  const mjData* d = impl_->d;
  for (int k = 0; k < 3; ++k) x[core::kX + k] = d->qpos[k];
  quat_to_euler_zyx(x + core::kPhi, d->qpos + 3);
  for (int k = 0; k < 3; ++k) x[core::kVx + k] = d->qvel[k];
  body_rate_to_euler_rate(x + core::kPhiDot, x + core::kPhi, d->qvel + 3);
}

void QuadPlant::truth(PlantTruth* out) const {
  Impl& s = *impl_;
  // MuJoCo's acceleration-stage data after a step belong to the previous
  // state; recompute them for the current state and forces so the
  // accelerometer is not one step stale.
  s.apply_forces();
  mj_forwardSkip(s.m, s.d, mjSTAGE_VEL, 0);
  const mjData* d = s.d;
  out->t_s = d->time;
  truth(out->x);
  for (int k = 0; k < 4; ++k) out->quat_WB[k] = d->qpos[3 + k];
  const double* R = d->xmat + 9 * s.body;
  for (int k = 0; k < 9; ++k) out->R_WB[k] = R[k];
  for (int k = 0; k < 3; ++k) {
    out->omega_B_radps[k] = d->sensordata[s.gyro_adr + k];
    out->specific_force_B_mps2[k] = d->sensordata[s.accel_adr + k];
    out->accel_W_mps2[k] = d->qacc[k];
    out->vel_B_mps[k] = R[0 + k] * d->qvel[0] + R[3 + k] * d->qvel[1] + R[6 + k] * d->qvel[2];
  }
  for (int i = 0; i < 4; ++i) out->rotor_radps[i] = s.w_radps[i];
}

const double* QuadPlant::rotor_speeds_radps() const {
  return impl_->w_radps;
}

void QuadPlant::set_rotor_thrust_scale(int rotor, double scale) {
  if (rotor < 0 || rotor >= core::kRotorCount || !(scale >= 0))
    throw SimError("QuadPlant::set_rotor_thrust_scale: rotor must be 0..3 and scale >= 0");
  impl_->runtime_scale[rotor] = scale;
}

void QuadPlant::set_external_force(const double force_W_N[3]) {
  for (int k = 0; k < 3; ++k) impl_->ext_force_W_N[k] = force_W_N[k];
}

double QuadPlant::hover_speed_radps() const {
  const core::QuadParams& p = impl_->cfg.params;
  return std::sqrt(p.mass_kg * p.gravity_mps2 / (4.0 * p.kt_N_per_radps2));
}

double QuadPlant::plant_mass_kg() const {
  return impl_->m->body_mass[impl_->body];
}

void QuadPlant::plant_inertia_kgm2(double diag[3]) const {
  for (int k = 0; k < 3; ++k) diag[k] = impl_->m->body_inertia[3 * impl_->body + k];
}

const PlantConfig& QuadPlant::config() const {
  return impl_->cfg;
}

long long QuadPlant::steps() const {
  return impl_->steps;
}

}  // namespace nmpcm::sim
