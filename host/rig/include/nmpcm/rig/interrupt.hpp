// Ctrl-C for sessions: SIGINT/SIGTERM set a flag the lockstep loop checks every
// tick; the session then ends cleanly (session_end with the error "interrupted",
// the log closed, report.json with "interrupted": true). A second signal while a
// stop is pending restores the default action (a stuck session can still be killed)
// and puts the kernel workers a real-time run raised back (kworker_boost.hpp).
#pragma once

namespace nmpcm::rig {

// Installs the handlers for SIGINT and SIGTERM (the CLI's `run` does; tests
// running sessions in-process need not). Idempotent.
void install_interrupt_handlers();

// The signal that asked the session to stop (SIGINT, SIGTERM), or 0.
int interrupt_signal();

// Asks the running session to stop as if `sig` had arrived (tests), or clears (0).
void request_interrupt(int sig);

}  // namespace nmpcm::rig
