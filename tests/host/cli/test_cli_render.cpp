// `nmpcm-rig render` through the real executable: a short hover session run
// in-process, then 3 PNG frames (decoded by ffmpeg, not blank) and a short MP4
// (ffprobe counts its frames); a missing log, a log without truth samples and a
// machine without EGL each give exit status 1 and a message that says why.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "nmpcm/cli/cli.hpp"
#include "nmpcm/rig/recorder.hpp"
#include "nmpcm/sim/render.hpp"
#include "rig_test_util.hpp"

namespace {

namespace fs = std::filesystem;
constexpr int kW = 160, kH = 120;

struct Proc {
  int status = -1;
  std::string out;  // stdout and stderr together
};

// Runs a shell command, stdout and stderr captured.
Proc sh(const std::string& cmd) {
  Proc r;
  FILE* p = popen((cmd + " 2>&1").c_str(), "r");
  if (!p) return r;
  char buf[4096];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof(buf), p)) > 0) r.out.append(buf, n);
  const int st = pclose(p);
  r.status = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return r;
}

Proc rig(const std::string& args, const std::string& env = "") {
  return sh(env + " '" + std::string(NMPCM_RIG_EXE) + "' " + args);
}

// A PNG decoded by ffmpeg to raw RGB24.
std::vector<unsigned char> decode_png(const std::string& path) {
  const Proc r = sh("ffmpeg -hide_banner -loglevel error -i '" + path +
                    "' -f rawvideo -pix_fmt rgb24 - 2>/dev/null");
  return std::vector<unsigned char>(r.out.begin(), r.out.end());
}

// The session every test renders (run once): 1.5 s of hover at 1 m, stepping to
// (0.3, 0, 1.2) so that the reference path has a length to draw.
class CliRender : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ =
        (fs::temp_directory_path() / ("nmpcm_cli_render_" + std::to_string(::getpid()))).string();
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    std::ofstream(dir_ + "/hover.json")
        << nmpcm::rig::test::step_scenario("test-hover-step", 1.5, 0.3, 0, 1.2, 1.0);
    std::ostringstream out, err;
    status_ = nmpcm::cli::run_cli({"run", "--scenario", dir_ + "/hover.json", "--controller",
                                   "nmpc-pid", "--mcu", "emulated", "--out", dir_ + "/run", "-q"},
                                  out, err);
    session_err_ = err.str();
  }
  static void TearDownTestSuite() { fs::remove_all(dir_); }
  void SetUp() override { ASSERT_EQ(status_, 0) << session_err_; }
  static void skip_without_egl() {
    std::string why;
    if (!nmpcm::sim::egl_available(&why)) GTEST_SKIP() << "no EGL here: " << why;
  }
  static std::string dir_;
  static int status_;
  static std::string session_err_;
};
std::string CliRender::dir_;
int CliRender::status_ = -1;
std::string CliRender::session_err_;

TEST_F(CliRender, ThreePngFramesDecodeAndAreNotBlank) {
  skip_without_egl();
  if (IsSkipped()) return;
  const std::string frames = dir_ + "/frames";
  const Proc r =
      rig("render '" + dir_ + "/run' --frames-dir '" + frames + "' --width " + std::to_string(kW) +
          " --height " + std::to_string(kH) + " --fps 10 --max-frames 3 --camera fixed");
  ASSERT_EQ(r.status, 0) << r.out;
  EXPECT_NE(r.out.find("rendered 3 frames"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("frame     3 / 3"), std::string::npos) << "progress line\n" << r.out;
  EXPECT_FALSE(fs::exists(frames + "/frame_00003.png"));
  for (int i = 0; i < 3; ++i) {
    char name[32];
    std::snprintf(name, sizeof(name), "/frame_%05d.png", i);
    const std::vector<unsigned char> px = decode_png(frames + name);
    ASSERT_EQ(px.size(), static_cast<size_t>(kW) * kH * 3) << name;
    const auto [lo, hi] = std::minmax_element(px.begin(), px.end());
    EXPECT_GT(*hi - *lo, 60) << name << ": no contrast";
    std::set<unsigned> colours;
    for (size_t k = 0; k + 2 < px.size(); k += 3)
      colours.insert(px[k] << 16 | px[k + 1] << 8 | px[k + 2]);
    EXPECT_GT(colours.size(), 20u) << name << ": nearly uniform";
    // The reference path is drawn in green: some pixels are clearly green.
    size_t green = 0;
    for (size_t k = 0; k + 2 < px.size(); k += 3)
      if (px[k + 1] > 120 && px[k + 1] > px[k] + 40 && px[k + 1] > px[k + 2] + 40) ++green;
    EXPECT_GT(green, 5u) << name << ": no reference path";
  }
}

TEST_F(CliRender, Mp4HasTheFramesAsked) {
  skip_without_egl();
  if (IsSkipped()) return;
  const std::string mp4 = dir_ + "/few.mp4";
  const Proc r =
      rig("render '" + dir_ + "/run/run.lcm' --out '" + mp4 + "' --width " + std::to_string(kW) +
          " --height " + std::to_string(kH) + " --fps 20 --max-frames 5 -q");
  ASSERT_EQ(r.status, 0) << r.out;
  ASSERT_TRUE(fs::exists(mp4));
  EXPECT_GT(fs::file_size(mp4), 0u);
  const Proc p =
      sh("ffprobe -v error -count_frames -select_streams v:0 -show_entries "
         "stream=nb_read_frames,width "
         "-of default=noprint_wrappers=1 '" +
         mp4 + "'");
  ASSERT_EQ(p.status, 0) << p.out;
  EXPECT_NE(p.out.find("nb_read_frames=5"), std::string::npos) << p.out;
  EXPECT_NE(p.out.find("width=" + std::to_string(kW)), std::string::npos) << p.out;
}

TEST_F(CliRender, MissingLogIsAnError) {
  const Proc r = rig("render '" + dir_ + "/no-such-run' --frames-dir '" + dir_ + "/nothing'");
  EXPECT_EQ(r.status, 1) << r.out;
  EXPECT_NE(r.out.find("no log at " + dir_ + "/no-such-run"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(dir_ + "/nothing"));
}

TEST_F(CliRender, LogWithoutTruthIsAnError) {
  // The session's manifest alone, in a log of its own.
  const nmpcm::rig::RunLog full = nmpcm::rig::read_log(dir_ + "/run/run.lcm");
  ASSERT_FALSE(full.truth.empty());
  {
    nmpcm::rig::Recorder rec(dir_ + "/manifest-only.lcm");
    rec.write(nmpcm::rig::kChManifest, 0, full.manifest);
    rec.close();
  }
  const Proc r = rig("render '" + dir_ + "/manifest-only.lcm' --out '" + dir_ + "/empty.mp4'");
  EXPECT_EQ(r.status, 1) << r.out;
  EXPECT_NE(r.out.find("no truth samples"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(dir_ + "/empty.mp4"));
}

TEST_F(CliRender, NoEglIsAClearError) {
  // glvnd finds no EGL vendor, as on a machine without Mesa's EGL.
  const Proc r = rig("render '" + dir_ + "/run' --frames-dir '" + dir_ + "/noegl' --max-frames 1",
                     "__EGL_VENDOR_LIBRARY_FILENAMES=/nonexistent/egl_vendor.json");
  EXPECT_EQ(r.status, 1) << r.out;
  EXPECT_NE(r.out.find("EGL"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("no OpenGL"), std::string::npos) << r.out;
}

TEST_F(CliRender, HelpNamesTheOptions) {
  const Proc r = rig("render --help");
  EXPECT_EQ(r.status, 0) << r.out;
  for (const char* o :
       {"--out", "--frames-dir", "--width", "--height", "--fps", "--camera", "--max-frames"})
    EXPECT_NE(r.out.find(o), std::string::npos) << o << "\n" << r.out;
}

}  // namespace
