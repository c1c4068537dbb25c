// Offscreen rendering: EGL surfaceless context (Mesa), MuJoCo's renderer into
// its offscreen framebuffer, raw RGB frames piped into ffmpeg.
#include "nmpcm/sim/render.hpp"

#include <EGL/egl.h>
#include <EGL/eglext.h>
#include <mujoco/mujoco.h>

#include <algorithm>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <vector>

#include "mujoco_util.hpp"
#include "nmpcm/sim/quad_plant.hpp"

namespace nmpcm::sim {
namespace {

std::string egl_error_name(EGLint e) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "0x%04x", static_cast<unsigned>(e));
  return buf;
}

// A current desktop-GL context without any surface (MuJoCo renders into its
// own framebuffer object, so no pbuffer or window is needed).
class EglContext {
 public:
  EglContext() {
    dpy_ = eglGetPlatformDisplay(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr);
    if (dpy_ == EGL_NO_DISPLAY)
      fail("eglGetPlatformDisplay(EGL_PLATFORM_SURFACELESS_MESA) gave no display");
    EGLint major = 0, minor = 0;
    if (!eglInitialize(dpy_, &major, &minor)) {
      dpy_ = EGL_NO_DISPLAY;
      fail("eglInitialize on the surfaceless platform failed");
    }
    // EGL_SURFACE_TYPE defaults to EGL_WINDOW_BIT, which the surfaceless
    // platform never offers: ask for pbuffer-capable configs (no surface is made).
    const EGLint attribs[] = {EGL_SURFACE_TYPE,
                              EGL_PBUFFER_BIT,
                              EGL_RED_SIZE,
                              8,
                              EGL_GREEN_SIZE,
                              8,
                              EGL_BLUE_SIZE,
                              8,
                              EGL_DEPTH_SIZE,
                              24,
                              EGL_RENDERABLE_TYPE,
                              EGL_OPENGL_BIT,
                              EGL_NONE};
    EGLConfig config = nullptr;
    EGLint n = 0;
    if (!eglChooseConfig(dpy_, attribs, &config, 1, &n) || n < 1)
      fail("eglChooseConfig found no RGB8/depth24 desktop-OpenGL config");
    if (!eglBindAPI(EGL_OPENGL_API)) fail("eglBindAPI(EGL_OPENGL_API) failed");
    ctx_ = eglCreateContext(dpy_, config, EGL_NO_CONTEXT, nullptr);
    if (ctx_ == EGL_NO_CONTEXT) fail("eglCreateContext (desktop OpenGL) failed");
    if (!eglMakeCurrent(dpy_, EGL_NO_SURFACE, EGL_NO_SURFACE, ctx_))
      fail("eglMakeCurrent without a surface failed (needs EGL_KHR_surfaceless_context)");
  }
  ~EglContext() { release(); }
  EglContext(const EglContext&) = delete;
  EglContext& operator=(const EglContext&) = delete;

 private:
  [[noreturn]] void fail(const std::string& what) {
    const EGLint e = eglGetError();
    release();
    throw RenderError("EGL: " + what + " (eglGetError " + egl_error_name(e) +
                      "); offscreen rendering needs EGL with Mesa's surfaceless platform "
                      "(packages libegl-mesa0, libgl1-mesa-dri)");
  }
  void release() {
    if (dpy_ != EGL_NO_DISPLAY) {
      eglMakeCurrent(dpy_, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
      if (ctx_ != EGL_NO_CONTEXT) eglDestroyContext(dpy_, ctx_);
      eglTerminate(dpy_);
    }
    dpy_ = EGL_NO_DISPLAY;
    ctx_ = EGL_NO_CONTEXT;
  }
  EGLDisplay dpy_ = EGL_NO_DISPLAY;
  EGLContext ctx_ = EGL_NO_CONTEXT;
};

std::string shell_quote(const std::string& s) {
  std::string out = "'";
  for (char c : s) {
    if (c == '\'')
      out += "'\\''";
    else
      out += c;
  }
  return out + "'";
}

// Ignores SIGPIPE while writing to ffmpeg so a dying encoder is an error, not a crash.
class SigpipeGuard {
 public:
  SigpipeGuard() { old_ = std::signal(SIGPIPE, SIG_IGN); }
  ~SigpipeGuard() { std::signal(SIGPIPE, old_); }

 private:
  void (*old_)(int);
};

// State at time t by linear interpolation between recorded samples (yaw the short way).
void state_at(const std::vector<TrajectorySample>& s, double t, double x[12]) {
  auto it = std::upper_bound(s.begin(), s.end(), t,
                             [](double v, const TrajectorySample& a) { return v < a.t_s; });
  if (it == s.begin()) {
    std::copy(s.front().x, s.front().x + 12, x);
    return;
  }
  if (it == s.end()) {
    std::copy(s.back().x, s.back().x + 12, x);
    return;
  }
  const TrajectorySample& a = *(it - 1);
  const TrajectorySample& b = *it;
  const double span = b.t_s - a.t_s;
  const double w = span > 0 ? (t - a.t_s) / span : 0.0;
  for (int k = 0; k < 12; ++k) {
    double d = b.x[k] - a.x[k];
    if (k >= 3 && k <= 5) d = std::remainder(d, 2.0 * M_PI);
    x[k] = a.x[k] + w * d;
  }
}

// Appends a capsule from p0 to p1 to the scene if there is room.
void add_segment(mjvScene* scn, const double p0[3], const double p1[3], double width_m,
                 const float rgba[4]) {
  if (scn->ngeom >= scn->maxgeom) return;
  mjvGeom* g = scn->geoms + scn->ngeom;
  mjv_initGeom(g, mjGEOM_CAPSULE, nullptr, nullptr, nullptr, rgba);
  mjv_makeConnector(g, mjGEOM_CAPSULE, width_m, p0[0], p0[1], p0[2], p1[0], p1[1], p1[2]);
  g->category = mjCAT_DECOR;
  ++scn->ngeom;
}

}  // namespace

bool egl_available(std::string* why_not) {
  try {
    EglContext ctx;
    return true;
  } catch (const RenderError& e) {
    if (why_not) *why_not = e.what();
    return false;
  }
}

std::string default_scene_model_path() {
  if (const char* env = std::getenv("NMPCM_SIM_SCENE_MODEL"); env && *env) return env;
  return NMPCM_SIM_SCENE_MODEL_PATH;
}

int render_trajectory(const std::vector<TrajectorySample>& samples,
                      const std::vector<std::array<double, 3>>& ref_path, const RenderOptions& opt,
                      const std::string& out_path) {
  if (samples.empty()) throw RenderError("render_trajectory: no samples");
  if (opt.width < 16 || opt.height < 16 || opt.width % 2 || opt.height % 2)
    throw RenderError("render_trajectory: width and height must be even and >= 16");
  if (!(opt.fps > 0)) throw RenderError("render_trajectory: fps must be > 0");
  if (opt.frames_dir.empty() && out_path.empty())
    throw RenderError("render_trajectory: give out_path or options.frames_dir");
  detail::install_mujoco_handlers();

  EglContext egl;  // first, so a machine without GL fails before any work

  const std::string model_path =
      opt.model_path.empty() ? default_scene_model_path() : opt.model_path;
  char err[1000] = "";
  mjModel* m = mj_loadXML(model_path.c_str(), nullptr, err, sizeof(err));
  if (!m) throw RenderError("render_trajectory: cannot load " + model_path + ": " + err);
  // An offscreen buffer of exactly the frame size (software GL pays per pixel),
  // clip planes in metres rather than in units of the tiny model's extent (the
  // skybox and a long path must not be clipped), and a brighter headlight.
  m->vis.global.offwidth = opt.width;
  m->vis.global.offheight = opt.height;
  m->vis.quality.shadowsize = std::min(m->vis.quality.shadowsize, 1024);
  const double model_extent = m->stat.extent > 0 ? m->stat.extent : 1.0;
  m->vis.map.znear = static_cast<float>(0.02 / model_extent);
  m->vis.map.zfar = static_cast<float>(400.0 / model_extent);
  for (int k = 0; k < 3; ++k) {
    m->vis.headlight.ambient[k] = 0.35f;
    m->vis.headlight.diffuse[k] = 0.55f;
  }
  mjData* d = mj_makeData(m);
  mjvScene scn;
  mjrContext con;
  mjvCamera cam;
  mjvOption vopt;
  mjv_defaultScene(&scn);
  mjr_defaultContext(&con);
  mjv_defaultCamera(&cam);
  mjv_defaultOption(&vopt);
  struct Cleanup {
    mjModel* m;
    mjData* d;
    mjvScene* scn;
    mjrContext* con;
    ~Cleanup() {
      mjr_freeContext(con);
      mjv_freeScene(scn);
      mj_deleteData(d);
      mj_deleteModel(m);
    }
  } cleanup{m, d, &scn, &con};
  // Software GL (llvmpipe) pays for every pixel and pass: no multisampling,
  // no reflection pass, coarser tessellation of the path's capsules, and at
  // most kMaxSegments segments per polyline.
  m->vis.quality.offsamples = 0;
  m->vis.quality.numslices = std::min(m->vis.quality.numslices, 12);
  m->vis.quality.numstacks = std::min(m->vis.quality.numstacks, 4);
  const int kMaxGeom = 1000;
  const size_t kMaxSegments = 300;
  mjv_makeScene(m, &scn, kMaxGeom);
  scn.flags[mjRND_REFLECTION] = 0;
  try {
    mjr_makeContext(m, &con, mjFONTSCALE_100);
  } catch (const SimError& e) {
    throw RenderError(
        std::string("render_trajectory: MuJoCo could not use the EGL/OpenGL context: ") + e.what());
  }
  mjr_setBuffer(mjFB_OFFSCREEN, &con);
  if (con.currentBuffer != mjFB_OFFSCREEN)
    throw RenderError("render_trajectory: MuJoCo has no offscreen framebuffer on this EGL context");

  // Extent of everything drawn, for the camera distance and the fixed camera's target.
  double lo[3] = {1e300, 1e300, 1e300}, hi[3] = {-1e300, -1e300, -1e300};
  auto extend = [&](const double* p) {
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::min(lo[k], p[k]);
      hi[k] = std::max(hi[k], p[k]);
    }
  };
  for (const auto& s : samples) extend(s.x);
  for (const auto& p : ref_path) extend(p.data());
  double centre[3], extent = 0;
  for (int k = 0; k < 3; ++k) {
    centre[k] = 0.5 * (lo[k] + hi[k]);
    extent = std::max(extent, hi[k] - lo[k]);
  }
  cam.type = mjCAMERA_FREE;
  cam.azimuth = opt.azimuth_deg;
  cam.elevation = opt.elevation_deg;
  const bool track = opt.camera != "fixed";
  cam.distance =
      opt.distance_m > 0 ? opt.distance_m : (track ? 2.5 : std::max(2.0, 1.6 * extent + 1.0));

  // Lines a few pixels wide whatever the camera distance.
  const double line_m = std::max(0.01, 2.5e-3 * cam.distance * 640.0 / opt.width);
  const double t0 = samples.front().t_s, t1 = samples.back().t_s;
  int n_frames = static_cast<int>(std::floor((t1 - t0) * opt.fps + 1e-9)) + 1;
  if (opt.max_frames > 0) n_frames = std::min(n_frames, opt.max_frames);

  std::string cmd = shell_quote(opt.ffmpeg) + " -hide_banner -loglevel error -y -f rawvideo" +
                    " -pix_fmt rgb24 -s " + std::to_string(opt.width) + "x" +
                    std::to_string(opt.height) + " -r " + std::to_string(opt.fps) +
                    " -i - -vf vflip ";
  if (!opt.frames_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(opt.frames_dir, ec);
    if (ec)
      throw RenderError("render_trajectory: cannot create " + opt.frames_dir + ": " + ec.message());
    cmd += "-start_number 0 " + shell_quote(opt.frames_dir + "/frame_%05d.png");
  } else {
    cmd += "-pix_fmt yuv420p " + shell_quote(out_path);
  }
  SigpipeGuard sigpipe;
  FILE* pipe = popen(cmd.c_str(), "w");
  if (!pipe) throw RenderError("render_trajectory: cannot start ffmpeg: " + cmd);

  const mjrRect viewport = {0, 0, opt.width, opt.height};
  std::vector<unsigned char> rgb(static_cast<size_t>(opt.width) * opt.height * 3);
  const float kRefRgba[4] = {0.1f, 0.8f, 0.2f, 0.9f};
  const float kTrailRgba[4] = {0.95f, 0.55f, 0.1f, 0.9f};
  bool write_failed = false;
  int frame = 0;
  for (; frame < n_frames && !write_failed; ++frame) {
    const double t = t0 + frame / opt.fps;
    double x[12];
    state_at(samples, t, x);
    for (int k = 0; k < 3; ++k) d->qpos[k] = x[k];
    euler_zyx_to_quat(d->qpos + 3, x + 3);
    mj_kinematics(m, d);
    for (int k = 0; k < 3; ++k) cam.lookat[k] = track ? x[k] : centre[k];
    mjv_updateScene(m, d, &vopt, nullptr, &cam, mjCAT_ALL, &scn);
    // Reference path, then the trail flown so far (decimated to fit the scene).
    const int room = std::min<int>(static_cast<int>(kMaxSegments), (scn.maxgeom - scn.ngeom) / 2);
    if (ref_path.size() > 1 && room > 0) {
      const size_t stride = std::max<size_t>(1, ref_path.size() / static_cast<size_t>(room));
      for (size_t i = stride; i < ref_path.size(); i += stride)
        add_segment(&scn, ref_path[i - stride].data(), ref_path[i].data(), line_m, kRefRgba);
    }
    {
      size_t n_past = 0;
      while (n_past < samples.size() && samples[n_past].t_s <= t) ++n_past;
      const int room2 = std::min<int>(static_cast<int>(kMaxSegments), scn.maxgeom - scn.ngeom);
      if (n_past > 1 && room2 > 0) {
        const size_t stride = std::max<size_t>(1, n_past / static_cast<size_t>(room2));
        for (size_t i = stride; i < n_past; i += stride)
          add_segment(&scn, samples[i - stride].x, samples[i].x, 0.7 * line_m, kTrailRgba);
      }
    }
    mjr_render(viewport, &scn, &con);
    mjr_readPixels(rgb.data(), nullptr, viewport, &con);
    if (std::fwrite(rgb.data(), 1, rgb.size(), pipe) != rgb.size()) write_failed = true;
    if (opt.on_frame) opt.on_frame(frame + 1, n_frames);
  }
  const int status = pclose(pipe);
  if (write_failed || status != 0)
    throw RenderError("render_trajectory: ffmpeg failed (exit status " + std::to_string(status) +
                      "): " + cmd);
  return frame;
}

}  // namespace nmpcm::sim
