#include "nmpcm/rig/host_controller.hpp"

#include "nmpcm/rig/session.hpp"

namespace nmpcm::rig {

std::unique_ptr<HostController> make_ipopt_controller(const sim::Scenario&, int) {
  throw SessionError("--controller nmpc-ipopt: this build has no host/ipopt (IpoptNmpc) yet");
}

}  // namespace nmpcm::rig
