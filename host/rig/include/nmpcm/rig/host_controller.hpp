// Controllers the host runs itself (--controller nmpc-ipopt): they get the
// state and the reference of the tick, and return rotor speeds through the same
// mixer the firmware uses. The MCU still answers every SensorFrame (ControllerKind
// kHold: it echoes, its command is ignored), so the link and the log look the same.
#pragma once

#include <memory>
#include <string>

#include "nmpcm/sim/scenario.hpp"

namespace nmpcm::rig {

// One host-side command.
struct HostCommand {
  double u[4] = {};            // [N, N m x3] before mixing
  double rotor_radps[4] = {};  // [rad/s] after the mixer
  int iterations = 0;          // solver iterations
  double solve_us = 0;         // [us] wall time of the solve on this host
  bool converged = true;       // the solver reached its tolerance
};

class HostController {
 public:
  virtual ~HostController() = default;
  // The command for state x (layout of quad_params.hpp) at time t_s.
  virtual HostCommand compute(double t_s, const double x[12], const sim::ReferenceSample& ref) = 0;
  // One line for the manifest: solver, horizon, tolerances.
  virtual std::string describe() const = 0;
};

// True when this build has host/ipopt.
bool have_ipopt_controller();

// The IPOPT-converged NMPC (host/ipopt): the full-state OCP of the firmware's
// nmpc-full (same model, weights, bounds, soft bounds, reference), solved
// to convergence each tick. horizon 0 = the firmware's default N.
// Throws SessionError if this build has no host/ipopt.
std::unique_ptr<HostController> make_ipopt_controller(const sim::Scenario& scenario, int horizon);

}  // namespace nmpcm::rig
