#include "nmpcm/rig/host_controller.hpp"

#include <cmath>
#include <string>
#include <vector>

#include "nmpcm/rig/session.hpp"

#include "nmpcm/core/full_state_reference.hpp"
#include "nmpcm/core/mixer.hpp"
#include "nmpcm/core/nmpc.hpp"
#include "nmpcm/ipopt/ipopt_nmpc.hpp"

namespace nmpcm::rig {

namespace {

// The firmware's compile-time NMPC shape (firmware/app/app.hpp defaults): the
// host solves the same discretised problem.
constexpr int kFirmwareDefaultHorizon = 10;
constexpr int kIntegratorSteps = 5;

double wrap_pi(double a) {
  while (a > M_PI) a -= 2 * M_PI;
  while (a < -M_PI) a += 2 * M_PI;
  return a;
}

class IpoptController final : public HostController {
 public:
  IpoptController(const ipopt::IpoptNmpcSettings& s, double mass_kg)
      : solver_(s), settings_(s), hover_N_(mass_kg * s.model.gravity_mps2) {}

  HostCommand compute(double, const double x[12], const sim::ReferenceSample& ref) override {
    constexpr int kNy = 16, kNyN = 12;
    const bool attitude = ref.mode == protocol::RefMode::kAttitude;
    const double psi_ref = x[5] + wrap_pi(ref.yaw_rad - x[5]);
    // The firmware's full-state references (app.cpp): the same guidance law and parameters.
    double y[kNy];
    double yN[kNyN];
    core::full_state_reference(x, ref.pos_W_m, psi_ref, hover_N_,
                               core::full_state_guidance_defaults<double>(), attitude, ref.att_rad,
                               y, yN);
    std::vector<double> yref(static_cast<size_t>(settings_.horizon) * kNy);
    for (int k = 0; k < settings_.horizon; ++k)
      for (int i = 0; i < kNy; ++i) yref[static_cast<size_t>(k * kNy + i)] = y[i];

    HostCommand c;
    ipopt::IpoptNmpcStats st;
    c.converged = solver_.solve(x, yref.data(), yN, c.u, &st);
    c.iterations = st.iterations;
    c.solve_us = st.solve_time_us;
    mixer_.mix(c.u, c.rotor_radps);
    return c;
  }

  std::string describe() const override {
    return "IpoptNmpc full-state, N = " + std::to_string(settings_.horizon) +
           ", ts = " + std::to_string(settings_.ts_s) + " s, RK4 x" +
           std::to_string(settings_.integrator_steps) + ", tol " + std::to_string(settings_.tol);
  }

 private:
  ipopt::IpoptNmpc solver_;
  ipopt::IpoptNmpcSettings settings_;
  double hover_N_;
  core::Mixer<double> mixer_{};
};

}  // namespace

bool have_ipopt_controller() {
  return true;
}

std::unique_ptr<HostController> make_ipopt_controller(const sim::Scenario& scenario, int horizon) {
  using Nmpc = core::Nmpc<double, 40, kIntegratorSteps>;
  Nmpc::Settings s = Nmpc::default_settings(core::CostLayout::kFullState);
  s.horizon = horizon > 0 ? horizon : kFirmwareDefaultHorizon;
  s.ts_s = scenario.control_period_s * core::kFullStateIntervalPeriods;  // as the firmware's
  ipopt::IpoptNmpcSettings is = ipopt::IpoptNmpcSettings::from_nmpc(s, kIntegratorSteps);
  is.tol = 1e-8;
  try {
    return std::make_unique<IpoptController>(is, s.model.mass_kg);
  } catch (const std::exception& e) {
    throw SessionError(std::string("--controller nmpc-ipopt: ") + e.what());
  }
}

}  // namespace nmpcm::rig
