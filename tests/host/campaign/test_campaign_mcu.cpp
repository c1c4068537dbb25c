// Campaigns on the MCU kinds that run the firmware outside the rig process: "pty" (the host
// board nmpcm-mcu-host behind a pseudo-terminal, found beside nmpcm-rig) and "qemu" (the
// Cortex-M7 image under qemu-system-arm). Each run is an ordinary run on that link.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cstdlib>
#include <string>

#include "campaign_test_util.hpp"

using nlohmann::json;
namespace t = nmpcm::campaign::test;

namespace {

// hover for duration_s with pid and nmpc-pid on the given MCU kind: two runs.
json mcu_spec(const std::string& mcu, double duration_s, const json& rig_args) {
  return {{"name", "mcu-" + mcu},
          {"scenarios", {"hover"}},
          {"controllers", {"pid", "nmpc-pid"}},
          {"mcu", mcu},
          {"duration_s", duration_s},
          {"timeout_s", 120},
          {"rig_args", rig_args},
          {"criteria", "ok and log_ok and tracking.final_error_m <= 0.1"},
          {"gates", {"pass_rate >= 1", "hangs == 0"}}};
}

// Runs the spec, checks that every run ran on the MCU kind and passed, then that a second
// invocation finds every run done.
void expect_campaign_on(const std::string& dir, const json& spec, const std::string& mcu) {
  t::write_json(dir + "/spec.json", spec);
  std::string out, err;
  ASSERT_EQ(t::campaign({dir + "/spec.json", "--out", dir + "/c", "--jobs", "2"}, &out, &err), 0)
      << out << err;
  const json s = t::read_json(dir + "/c/campaign.json");
  EXPECT_EQ(s["totals"]["runs"], 2);
  EXPECT_EQ(s["totals"]["passed"], 2);
  for (const auto& r : s["runs"]) {
    const std::string rd = r["dir"].get<std::string>();
    EXPECT_EQ(t::read_json(rd + "/manifest.json")["mcu"], mcu) << rd;
    EXPECT_EQ(t::read_json(rd + "/report.json")["mcu"], mcu) << rd;
    EXPECT_EQ(r["log_ok"], true) << rd;
    EXPECT_GT(r["max_rss_kb"].get<int64_t>(), 1000) << rd;
  }
  ASSERT_EQ(t::campaign({dir + "/spec.json", "--out", dir + "/c"}, &out, &err), 0) << out << err;
  EXPECT_NE(err.find("2 runs, 2 done already, 0 to run"), std::string::npos) << err;
}

}  // namespace

#ifndef NMPCM_CAMPAIGN_QEMU
TEST(CampaignMcu, PtyRunsTheHostBoardBehindAPseudoTerminal) {
  expect_campaign_on(t::scratch_dir("pty"), mcu_spec("pty", 0.5, json::array()), "pty");
}
#else
TEST(CampaignMcuQemu, QemuRunsTheCortexM7Image) {
  const char* env = std::getenv("NMPCM_M7_FIRMWARE");
  const std::string image =
      env != nullptr && *env != '\0' ? std::string(env) : std::string(NMPCM_M7_FIRMWARE_IMAGE);
  if (::access(image.c_str(), R_OK) != 0) {
    // A build that makes the image (NMPCM_BUILD_M7) must have it; elsewhere this is a skip.
    if (NMPCM_M7_IMAGE_REQUIRED) FAIL() << "no firmware image at " << image;
    GTEST_SKIP() << "no firmware image at " << image;
  }
  expect_campaign_on(t::scratch_dir("qemu"), mcu_spec("qemu", 0.3, {"--qemu-image", image}),
                     "qemu");
}
#endif
