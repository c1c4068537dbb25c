// `nmpcm-rig report`: every plot of a run decodes as a PNG and is not blank, the
// HTML references only files that exist (its images are embedded), report.md
// links every plot.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "nmpcm/rig/report.hpp"
#include "nmpcm/rig/session.hpp"
#include "rig_test_util.hpp"

using namespace nmpcm::rig;
using namespace nmpcm::rig::test;

TEST(ReportPlots, TwoRunsOverlaidDecodeAndAreNotBlank) {
  std::vector<std::string> runs;
  for (const char* c : {"pid", "nmpc-pid"}) {
    SessionOptions o;
    o.scenario = "plot-step";
    o.scenario_json = step_scenario("plot-step", 2.0, 1, 0, 1.2);
    o.controller = nmpcm::rig::ControllerChoice::parse(c);
    o.out_dir = scratch_dir(c);
    runs.push_back(run_session(o).out_dir);
  }
  const std::string out = scratch_dir("report");
  const std::vector<std::string> files = make_report(runs, out);
  std::vector<std::string> pngs;
  for (const auto& f : files) {
    ASSERT_TRUE(std::filesystem::exists(f)) << f;
    if (f.size() > 4 && f.compare(f.size() - 4, 4, ".png") == 0) pngs.push_back(f);
  }
  ASSERT_EQ(pngs.size(), 8u);
  // Decoded by matplotlib (libpng): an image with more than one colour in it.
  std::string cmd =
      "/usr/bin/python3 -c 'import sys, matplotlib.image as m, numpy as n\n"
      "for p in sys.argv[1:]:\n"
      "    a = m.imread(p)\n"
      "    assert a.ndim == 3 and a.shape[0] > 100 and a.shape[1] > 100, p\n"
      "    assert float(n.std(a[..., :3])) > 0.01, p + \" is blank\"\n'";
  for (const auto& p : pngs) cmd += " " + p;
  EXPECT_EQ(std::system(cmd.c_str()), 0);

  std::ifstream h(out + "/report.html");
  std::stringstream html;
  html << h.rdbuf();
  const std::string text = html.str();
  // Every src="..." / href="..." (a plain scan: std::regex recurses per character
  // and overflows the stack on the embedded base64).
  int refs = 0;
  for (const std::string attr : {"src=\"", "href=\""}) {
    for (size_t at = text.find(attr); at != std::string::npos; at = text.find(attr, at + 1)) {
      const size_t begin = at + attr.size(), end = text.find('"', begin);
      ASSERT_NE(end, std::string::npos);
      const std::string target = text.substr(begin, end - begin);
      ++refs;
      if (target.rfind("data:", 0) == 0) continue;  // embedded
      EXPECT_TRUE(std::filesystem::exists(out + "/" + target)) << target;
    }
  }
  EXPECT_EQ(refs, 8);
  EXPECT_NE(text.find("nmpc-pid"), std::string::npos);

  std::ifstream md(out + "/report.md");
  std::stringstream mds;
  mds << md.rdbuf();
  for (const auto& p : pngs)
    EXPECT_NE(mds.str().find("(" + std::filesystem::path(p).filename().string() + ")"),
              std::string::npos)
        << p;
}
