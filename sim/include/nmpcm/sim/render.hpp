// Offscreen rendering of a recorded trajectory with MuJoCo on EGL (surfaceless
// Mesa), encoded by ffmpeg to MP4 or written as PNG frames. Host only.
#pragma once

#include <array>
#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

namespace nmpcm::sim {

// No OpenGL: EGL could not give a context. what() names EGL and the failing call.
class RenderError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// One recorded instant.
struct TrajectorySample {
  double t_s = 0;
  double x[12] = {};  // state layout of quad_params.hpp
};

struct RenderOptions {
  int width = 640;
  int height = 480;
  double fps = 30;
  // Camera: "track" follows the vehicle, "fixed" looks at the path's centre.
  std::string camera = "track";
  double distance_m = 0;  // 0: chosen from the path extent
  double azimuth_deg = 135;
  double elevation_deg = -25;
  std::string frames_dir;  // non-empty: write frame_00000.png ... here instead of a video
  int max_frames = 0;      // 0: the whole trajectory
  std::string ffmpeg = "ffmpeg";
  std::string model_path;  // empty: default_scene_model_path()
  // Called after each frame with (frames done, frames in total), e.g. for a progress line.
  std::function<void(int, int)> on_frame;
};

// Path of sim/models/quadrotor_scene.xml, the physics model with a floor, a sky and a light
// ($NMPCM_SIM_SCENE_MODEL overrides).
std::string default_scene_model_path();

// Renders samples (interpolated to fps) with the reference path drawn as a
// polyline, to out_path (MP4 via ffmpeg) or to options.frames_dir as PNGs.
// Returns the number of frames written. Throws RenderError (no EGL/GL, ffmpeg failure).
int render_trajectory(const std::vector<TrajectorySample>& samples,
                      const std::vector<std::array<double, 3>>& ref_path,
                      const RenderOptions& options, const std::string& out_path);

// True when an EGL surfaceless context can be created; why it cannot otherwise.
bool egl_available(std::string* why_not);

}  // namespace nmpcm::sim
