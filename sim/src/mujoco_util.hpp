// Internal: MuJoCo process-wide setup shared by the plant and the renderer.
#pragma once

namespace nmpcm::sim::detail {

// Replaces MuJoCo's default error handler (which waits on stdin, hanging a
// headless run) with one that throws SimError; warnings go to stderr.
void install_mujoco_handlers();

}  // namespace nmpcm::sim::detail
