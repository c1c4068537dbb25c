#include "nmpcm/rig/interrupt.hpp"

#include <csignal>

#include "nmpcm/rig/kworker_boost.hpp"

namespace nmpcm::rig {

namespace {

volatile std::sig_atomic_t g_signal = 0;

extern "C" void on_stop_signal(int sig) {
  if (g_signal != 0) {
    // Second signal: the user wants out; the kernel workers the run raised go back to
    // their policy now (async-signal-safe), and the default action is next.
    kworker_boost_emergency_restore();
    std::signal(sig, SIG_DFL);
  }
  g_signal = sig;
}

}  // namespace

void install_interrupt_handlers() {
  struct sigaction sa {};
  sa.sa_handler = on_stop_signal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = 0;  // no SA_RESTART: a blocking read returns EINTR and the loop sees the flag
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
}

int interrupt_signal() {
  return static_cast<int>(g_signal);
}

void request_interrupt(int sig) {
  g_signal = sig;
}

}  // namespace nmpcm::rig
