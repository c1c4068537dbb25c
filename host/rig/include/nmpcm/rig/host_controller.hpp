// Controllers the host runs itself (--controller nmpc-ipopt): they get the
// truth state and the reference, return rotor speeds through the same mixer
// the firmware uses.
#pragma once

#include <memory>

#include "nmpcm/sim/scenario.hpp"

namespace nmpcm::rig {

// One host-side command.
struct HostCommand {
  double u[4] = {};            // [N, N m x3] before mixing
  double rotor_radps[4] = {};  // [rad/s] after the mixer
  int iterations = 0;          // solver iterations
};

class HostController {
 public:
  virtual ~HostController() = default;
  // The command for state x (layout of quad_params.hpp) at time t_s.
  virtual HostCommand compute(double t_s, const double x[12], const sim::ReferenceSample& ref) = 0;
};

// The IPOPT-converged NMPC (host/ipopt). horizon 0 = the default N.
// Throws SessionError if this build has no host/ipopt.
std::unique_ptr<HostController> make_ipopt_controller(const sim::Scenario& scenario, int horizon);

}  // namespace nmpcm::rig
