// `nmpcm-rig render LOG`: a video (MP4) or PNG frames of a recorded run, drawn
// offscreen by MuJoCo (sim::render_trajectory) with the reference path.
#include "commands.hpp"

#include <unistd.h>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <ostream>
#include <vector>

#include "nmpcm/protocol/messages.hpp"
#include "nmpcm/rig/recorder.hpp"
#include "nmpcm/sim/render.hpp"
#include "nmpcm/sim/scenario.hpp"

namespace nmpcm::cli {

namespace {

namespace fs = std::filesystem;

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

// The reference path to draw: the manifest's scenario sampled over the recorded
// span; if the manifest has no usable scenario, the position references the log
// recorded (truth_t.ref_pos_W_m). Sets *origin to where it came from.
std::vector<std::array<double, 3>> reference_of(const rig::RunLog& log, double t_end_s,
                                                std::string* origin) {
  try {
    const nlohmann::json man = nlohmann::json::parse(log.manifest.json);
    const std::string text = man.value("scenario_json", std::string());
    if (!text.empty()) {
      sim::Scenario s = sim::parse_scenario(text, "manifest of " + log.manifest.scenario);
      s.duration_s = t_end_s;
      *origin = "scenario " + s.name;
      return sim::reference_path(s);
    }
  } catch (const std::exception& e) {
    *origin = std::string("recorded references (manifest scenario unusable: ") + e.what() + ")";
  }
  if (origin->empty()) *origin = "recorded references (no scenario in the manifest)";
  std::vector<std::array<double, 3>> path;
  for (const auto& tr : log.truth) {
    if (tr.ref_mode != static_cast<int8_t>(protocol::RefMode::kPosition)) continue;
    const std::array<double, 3> p = {tr.ref_pos_W_m[0], tr.ref_pos_W_m[1], tr.ref_pos_W_m[2]};
    if (path.empty() || path.back() != p) path.push_back(p);
  }
  return path;
}

// Progress on err: one line redrawn in place on a terminal, else a line every ~2 s.
class FrameProgress {
 public:
  FrameProgress(std::ostream& err, bool tty)
      : err_(err), tty_(tty), start_(std::chrono::steady_clock::now()) {}
  void operator()(int done, int total) {
    const double wall =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    if (!tty_ && wall - last_wall_ < 2.0 && done != total) return;
    last_wall_ = wall;
    char b[160];
    std::snprintf(b, sizeof(b), "  frame %5d / %d  %5.1f fps rendered, %.1f s wall", done, total,
                  wall > 0 ? done / wall : 0.0, wall);
    if (tty_) {
      err_ << "\r" << b << std::flush;
      drawn_ = true;
    } else {
      err_ << b << "\n";
    }
  }
  void finish() {
    if (drawn_) err_ << "\n";
    drawn_ = false;
  }
  double wall_s() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }

 private:
  std::ostream& err_;
  bool tty_;
  std::chrono::steady_clock::time_point start_;
  double last_wall_ = -1e9;
  bool drawn_ = false;
};

CLI::App* add_render_options(CLI::App& app, RenderArgs& a) {
  CLI::App* c = app.add_subcommand("render",
                                   "Video of a recorded run: MuJoCo offscreen (EGL surfaceless) "
                                   "with the reference path, encoded "
                                   "by ffmpeg to MP4, or PNG frames");
  c->add_option("log", a.log, "The run's log (OUT/run.lcm) or its folder")->required();
  auto* out = c->add_option("--out", a.out, "MP4 file to write (default: <log folder>/run.mp4)");
  c->add_option("--frames-dir", a.frames_dir,
                "Write PNG frames frame_00000.png ... here instead of a video")
      ->excludes(out);
  c->add_option("--width", a.width, "Frame width [px] (even for MP4)")
      ->capture_default_str()
      ->check(CLI::Range(16, 4096));
  c->add_option("--height", a.height, "Frame height [px] (even for MP4)")
      ->capture_default_str()
      ->check(CLI::Range(16, 4096));
  c->add_option("--fps", a.fps, "Frames per second of simulated time")
      ->capture_default_str()
      ->check(CLI::Range(0.1, 240.0));
  c->add_option("--camera", a.camera,
                "track (follows the vehicle) | fixed (looks at the path's centre)")
      ->capture_default_str()
      ->check(CLI::IsMember({"track", "fixed"}));
  c->add_option("--max-frames", a.max_frames, "Stop after this many frames (0: the whole run)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  c->add_flag("-q,--quiet", a.quiet, "No progress line");
  return c;
}

int run_render(const RenderArgs& a, std::ostream& out, std::ostream& err) {
  const char* me = "nmpcm-rig render";
  std::string log_path = a.log;
  if (fs::is_directory(log_path)) log_path = (fs::path(log_path) / "run.lcm").string();
  if (!fs::is_regular_file(log_path)) {
    err << me << ": error: no log at " << log_path << " (give a run's run.lcm or its folder)\n";
    return 1;
  }
  const bool to_frames = !a.frames_dir.empty();
  std::string out_path = a.out;
  if (!to_frames && out_path.empty())
    out_path = (fs::path(log_path).parent_path() / "run.mp4").string();
  if (!to_frames && (a.width % 2 != 0 || a.height % 2 != 0)) {
    err << me << ": error: an MP4 needs an even width and height (got " << a.width << " x "
        << a.height << ")\n";
    return 2;
  }
  try {
    const rig::RunLog log = rig::read_log(log_path);
    const std::string incompatible = rig::check_log_compatible(log);
    if (!incompatible.empty()) {
      err << me << ": refused: " << log_path << ": " << incompatible << "\n";
      return 1;
    }
    if (log.truth.empty()) {
      err << me << ": error: " << log_path << " has no truth samples (channel " << rig::kChTruth
          << "): nothing to draw\n";
      return 1;
    }
    std::vector<sim::TrajectorySample> samples;
    samples.reserve(log.truth.size());
    for (const auto& tr : log.truth) {
      sim::TrajectorySample s;
      s.t_s = static_cast<double>(tr.utime) * 1e-6;
      std::copy(tr.state, tr.state + 12, s.x);
      samples.push_back(s);
    }
    std::string ref_origin;
    const auto ref = reference_of(log, samples.back().t_s, &ref_origin);

    sim::RenderOptions o;
    o.width = a.width;
    o.height = a.height;
    o.fps = a.fps;
    o.camera = a.camera;
    o.max_frames = a.max_frames;
    o.frames_dir = a.frames_dir;
    FrameProgress progress(err, isatty(STDERR_FILENO) != 0 && &err == &std::cerr);
    if (!a.quiet) {
      o.on_frame = [&](int done, int total) { progress(done, total); };
      err << me << ": " << samples.size() << " truth samples (" << samples.front().t_s << " .. "
          << samples.back().t_s << " s) of " << log_path << ", reference from " << ref_origin
          << " (" << ref.size() << " points); " << a.width << " x " << a.height << " at " << a.fps
          << " fps, camera " << a.camera << "\n";
    }
    // The renderer asks for the surfaceless platform itself; this also steers
    // any EGL client that consults the variable.
    setenv("EGL_PLATFORM", "surfaceless", 0);
    if (!to_frames) {
      const fs::path parent = fs::path(out_path).parent_path();
      if (!parent.empty()) fs::create_directories(parent);
    }
    int n = 0;
    try {
      n = sim::render_trajectory(samples, ref, o, to_frames ? std::string() : out_path);
    } catch (const sim::RenderError& e) {
      progress.finish();
      err << me << ": error: " << e.what() << "\n";
      std::string why;
      if (!sim::egl_available(&why))
        err << "  no OpenGL on this machine: EGL gave no context, nothing was rendered\n";
      return 1;
    }
    progress.finish();
    char b[64];
    std::snprintf(b, sizeof(b), "%.2f s of video in %.1f s wall", n / a.fps, progress.wall_s());
    out << "rendered " << n << " frames (" << b << ") to "
        << (to_frames ? a.frames_dir + "/frame_%05d.png" : out_path) << "\n";
    return 0;
  } catch (const std::exception& e) {
    err << me << ": error: " << e.what() << "\n";
    return 1;
  }
}

class RenderCommand final : public Command {
 public:
  explicit RenderCommand(CLI::App& app) { sub = add_render_options(app, args_); }
  int run(std::ostream& out, std::ostream& err) override { return run_render(args_, out, err); }

 private:
  RenderArgs args_;
};

}  // namespace

std::unique_ptr<Command> add_render_command(CLI::App& app) {
  return std::make_unique<RenderCommand>(app);
}

}  // namespace nmpcm::cli
