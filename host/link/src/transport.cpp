#include "nmpcm/link/transport.hpp"

#include <unistd.h>

#include <climits>

#include "nmpcm/link/process_transport.hpp"
#include "nmpcm/link/serial_transport.hpp"
#if NMPCM_LINK_HAVE_EMULATED
#include "nmpcm/link/emulated_transport.hpp"
#endif

#ifndef NMPCM_LINK_DEFAULT_BIN_DIR
#define NMPCM_LINK_DEFAULT_BIN_DIR "build/bin"
#endif
#ifndef NMPCM_LINK_DEFAULT_M7_DIR
#define NMPCM_LINK_DEFAULT_M7_DIR "build/m7/bin"
#endif

namespace nmpcm::link {

Transport::~Transport() = default;

bool Transport::reconnect(std::chrono::milliseconds /*timeout*/) {
  return false;
}

void Transport::set_mcu_time_us(uint64_t /*t_us*/) {}

bool Transport::reset_mcu() {
  return false;
}

std::vector<std::string> transport_specs() {
  return {"emulated", "pty", "qemu", "serial:PATH"};
}

namespace {

std::string self_dir() {
  char buf[PATH_MAX];
  const ssize_t n = ::readlink("/proc/self/exe", buf, sizeof buf - 1);
  if (n <= 0) return ".";
  std::string path(buf, static_cast<size_t>(n));
  const size_t slash = path.rfind('/');
  return slash == std::string::npos ? "." : path.substr(0, slash);
}

// nmpcm-mcu-host next to the running program (build/bin/ holds every executable), then
// the build tree this library was configured in.
std::string default_host_exe() {
  const std::string beside = self_dir() + "/nmpcm-mcu-host";
  if (::access(beside.c_str(), X_OK) == 0) return beside;
  return std::string(NMPCM_LINK_DEFAULT_BIN_DIR) + "/nmpcm-mcu-host";
}

}  // namespace

std::string default_qemu_image() {
  // The boards helper's QEMU image (docs/boards.md): nmpcm-m7-firmware.elf in the cross
  // build's bin dir, next to the running program's build tree first.
  const std::vector<std::string> dirs{self_dir() + "/../m7/bin", NMPCM_LINK_DEFAULT_M7_DIR};
  for (const auto& dir : dirs) {
    const std::string image = dir + "/nmpcm-m7-firmware.elf";
    if (::access(image.c_str(), R_OK) == 0) return image;
  }
  return std::string(NMPCM_LINK_DEFAULT_M7_DIR) + "/nmpcm-m7-firmware.elf";
}

std::unique_ptr<Transport> open_serial(const std::string& device_path, const LinkOptions& options) {
  return std::make_unique<SerialTransport>(device_path, options);
}

std::unique_ptr<Transport> open_transport(const std::string& mcu_spec, const LinkOptions& options) {
  if (mcu_spec == "emulated") {
#if NMPCM_LINK_HAVE_EMULATED
    return std::make_unique<EmulatedTransport>(options.boot_counter);
#else
    throw LinkError(LinkErrorKind::kNotImplemented,
                    "link: --mcu emulated needs firmware/boards/host (nmpcm_board_host), which "
                    "this build does not have");
#endif
  }
  if (mcu_spec == "pty") {
    const std::string exe =
        options.firmware_host_exe.empty() ? default_host_exe() : options.firmware_host_exe;
    return std::make_unique<PtyTransport>(exe, options);
  }
  if (mcu_spec == "qemu") {
    const std::string image =
        options.qemu_image.empty() ? default_qemu_image() : options.qemu_image;
    return std::make_unique<QemuTransport>(image, options);
  }
  const std::string prefix = "serial:";
  if (mcu_spec.compare(0, prefix.size(), prefix) == 0 && mcu_spec.size() > prefix.size()) {
    return open_serial(mcu_spec.substr(prefix.size()), options);
  }
  throw LinkError(LinkErrorKind::kBadSpec,
                  "link: unknown --mcu '" + mcu_spec +
                      "': use emulated, pty, qemu or serial:/dev/ttyACM0 (any device path)");
}

}  // namespace nmpcm::link
