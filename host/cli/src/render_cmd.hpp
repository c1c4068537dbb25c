// `nmpcm-rig render LOG`: a video (MP4) or PNG frames of a recorded run, drawn
// offscreen by MuJoCo (sim::render_trajectory) with the reference path.
#pragma once

#include <iosfwd>
#include <string>

namespace CLI {
class App;
}

namespace nmpcm::cli {

struct RenderArgs {
  std::string log;         // the run's run.lcm or its folder
  std::string out;         // MP4 (default: <log folder>/run.mp4)
  std::string frames_dir;  // non-empty: PNG frames here instead of a video
  int width = 640;
  int height = 480;
  double fps = 30;
  std::string camera = "track";
  int max_frames = 0;
  bool quiet = false;
};

// Adds the `render` subcommand to app; parsing fills a.
CLI::App* add_render_command(CLI::App& app, RenderArgs& a);

// Runs it: 0 done, 1 the render failed (no log, no truth samples, no GL, ffmpeg), 2 bad usage.
int run_render(const RenderArgs& a, std::ostream& out, std::ostream& err);

}  // namespace nmpcm::cli
