// Offscreen rendering: a few frames of a short trajectory to PNG, decoded back
// by ffmpeg and checked not to be blank; then a short MP4.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "nmpcm/sim/render.hpp"

namespace {

namespace fs = std::filesystem;
using nmpcm::sim::RenderOptions;
using nmpcm::sim::TrajectorySample;

constexpr int kW = 160, kH = 120;

// A climb along a diagonal with some roll, and its reference path.
void make_path(std::vector<TrajectorySample>* samples, std::vector<std::array<double, 3>>* ref) {
  for (int k = 0; k <= 100; ++k) {
    TrajectorySample s;
    s.t_s = 0.01 * k;
    s.x[0] = 0.5 * s.t_s;
    s.x[1] = 0.5 * s.t_s;
    s.x[2] = 0.15 + s.t_s;
    s.x[3] = 0.2 * std::sin(6 * s.t_s);
    samples->push_back(s);
    ref->push_back({0.6 * s.t_s, 0.6 * s.t_s, 0.15 + 1.1 * s.t_s});
  }
}

// Decodes a PNG with ffmpeg into raw RGB24 (kW x kH).
std::vector<unsigned char> decode_png(const std::string& path) {
  const std::string cmd =
      "ffmpeg -hide_banner -loglevel error -i '" + path + "' -f rawvideo -pix_fmt rgb24 -";
  FILE* p = popen(cmd.c_str(), "r");
  std::vector<unsigned char> out;
  if (!p) return out;
  unsigned char buf[4096];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof(buf), p)) > 0) out.insert(out.end(), buf, buf + n);
  pclose(p);
  return out;
}

fs::path fresh_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

void skip_without_egl() {
  std::string why;
  if (!nmpcm::sim::egl_available(&why)) GTEST_SKIP() << "no EGL here: " << why;
}

TEST(Render, FramesToPngAreNotBlank) {
  skip_without_egl();
  if (IsSkipped()) return;
  std::vector<TrajectorySample> samples;
  std::vector<std::array<double, 3>> ref;
  make_path(&samples, &ref);
  const fs::path dir = fresh_dir("nmpcm_render_png");
  RenderOptions opt;
  opt.width = kW;
  opt.height = kH;
  opt.fps = 10;
  opt.max_frames = 3;
  opt.frames_dir = dir.string();
  const int n = nmpcm::sim::render_trajectory(samples, ref, opt, "");
  ASSERT_EQ(n, 3);
  std::vector<unsigned char> first;
  for (int i = 0; i < 3; ++i) {
    char name[32];
    std::snprintf(name, sizeof(name), "frame_%05d.png", i);
    const fs::path f = dir / name;
    ASSERT_TRUE(fs::exists(f)) << f;
    const auto rgb = decode_png(f.string());
    ASSERT_EQ(rgb.size(), static_cast<size_t>(kW * kH * 3)) << f;
    // Not blank: many distinct colours and a real spread of brightness.
    double sum = 0, sq = 0;
    std::vector<bool> seen(1 << 15, false);
    int distinct = 0;
    for (size_t p = 0; p < rgb.size(); p += 3) {
      const double y = 0.299 * rgb[p] + 0.587 * rgb[p + 1] + 0.114 * rgb[p + 2];
      sum += y;
      sq += y * y;
      const int key = ((rgb[p] >> 3) << 10) | ((rgb[p + 1] >> 3) << 5) | (rgb[p + 2] >> 3);
      if (!seen[key]) {
        seen[key] = true;
        ++distinct;
      }
    }
    const double npx = kW * kH;
    const double stdev = std::sqrt(sq / npx - (sum / npx) * (sum / npx));
    EXPECT_GT(stdev, 4.0) << f;  // a uniform (blank) frame has 0
    EXPECT_GT(distinct, 20) << f;
    // The green reference path is drawn somewhere.
    int green = 0;
    for (size_t p = 0; p < rgb.size(); p += 3)
      if (rgb[p + 1] > 120 && rgb[p + 1] > rgb[p] + 40 && rgb[p + 1] > rgb[p + 2] + 40) ++green;
    EXPECT_GT(green, 10) << f;
    if (i == 0) first = rgb;
    if (i == 2) {
      EXPECT_NE(rgb, first) << "the vehicle moved, the frames must differ";
    }
  }
  if (!std::getenv("NMPCM_KEEP_RENDER")) fs::remove_all(dir);  // set it to look at the frames
}

TEST(Render, Mp4ThroughFfmpeg) {
  skip_without_egl();
  if (IsSkipped()) return;
  std::vector<TrajectorySample> samples;
  std::vector<std::array<double, 3>> ref;
  make_path(&samples, &ref);
  const fs::path dir = fresh_dir("nmpcm_render_mp4");
  RenderOptions opt;
  opt.width = kW;
  opt.height = kH;
  opt.fps = 5;
  opt.camera = "fixed";
  const fs::path out = dir / "run.mp4";
  const int n = nmpcm::sim::render_trajectory(samples, ref, opt, out.string());
  EXPECT_EQ(n, 6);  // 1 s at 5 fps, both ends
  ASSERT_TRUE(fs::exists(out));
  EXPECT_GT(fs::file_size(out), 1000u);
  fs::remove_all(dir);
}

TEST(Render, ClearErrors) {
  std::vector<TrajectorySample> samples(2);
  samples[1].t_s = 1;
  RenderOptions opt;
  opt.width = 15;
  EXPECT_THROW(nmpcm::sim::render_trajectory(samples, {}, opt, "x.mp4"), nmpcm::sim::RenderError);
  EXPECT_THROW(nmpcm::sim::render_trajectory({}, {}, RenderOptions(), "x.mp4"),
               nmpcm::sim::RenderError);
  skip_without_egl();
  if (IsSkipped()) return;
  RenderOptions bad;
  bad.width = 32;
  bad.height = 32;
  bad.ffmpeg = "/nonexistent/ffmpeg";
  try {
    nmpcm::sim::render_trajectory(samples, {}, bad,
                                  (fresh_dir("nmpcm_render_err") / "o.mp4").string());
    FAIL() << "no exception";
  } catch (const nmpcm::sim::RenderError& e) {
    EXPECT_NE(std::string(e.what()).find("ffmpeg"), std::string::npos) << e.what();
  }
}

// Run by the ctest entry sim_render_no_egl with glvnd pointed at no EGL vendor,
// as on a machine without GL: the error must say what is missing.
TEST(RenderNoEgl, IsAClearError) {
  if (!std::getenv("NMPCM_TEST_NO_EGL")) GTEST_SKIP() << "only under the sim_render_no_egl entry";
  std::string why;
  EXPECT_FALSE(nmpcm::sim::egl_available(&why));
  EXPECT_NE(why.find("EGL"), std::string::npos) << why;
  std::vector<TrajectorySample> samples(2);
  samples[1].t_s = 1;
  try {
    nmpcm::sim::render_trajectory(samples, {}, RenderOptions(), "/tmp/never.mp4");
    FAIL() << "no exception";
  } catch (const nmpcm::sim::RenderError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("EGL"), std::string::npos) << what;
    EXPECT_NE(what.find("libegl-mesa0"), std::string::npos) << what;
  }
}

}  // namespace
