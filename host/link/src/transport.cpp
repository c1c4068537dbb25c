#include "nmpcm/link/transport.hpp"

namespace nmpcm::link {

Transport::~Transport() = default;

bool Transport::reconnect(std::chrono::milliseconds /*timeout*/) {
  return false;
}

void Transport::set_mcu_time_us(uint64_t /*t_us*/) {}

std::vector<std::string> transport_specs() {
  return {"emulated", "pty", "qemu", "serial:PATH"};
}

std::unique_ptr<Transport> open_transport(const std::string& mcu_spec,
                                          const LinkOptions& /*options*/) {
  throw LinkError(LinkErrorKind::kNotImplemented, "link: '" + mcu_spec + "' not implemented yet");
}

std::unique_ptr<Transport> open_serial(const std::string& device_path,
                                       const LinkOptions& /*options*/) {
  throw LinkError(LinkErrorKind::kNotImplemented,
                  "link: serial " + device_path + " not implemented yet");
}

}  // namespace nmpcm::link
