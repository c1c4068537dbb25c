// Helpers of the campaign tests: a scratch folder per test, JSON files.
#pragma once

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "nmpcm/campaign/cli.hpp"
#include "rig_test_util.hpp"

namespace nmpcm::campaign::test {

// A fresh folder named after the running test (the rig tests' helper).
using nmpcm::rig::test::scratch_dir;

inline void write_json(const std::string& path, const nlohmann::json& j) {
  std::ofstream(path) << j.dump(2) << "\n";
}

inline nlohmann::json read_json(const std::string& path) {
  std::ifstream f(path);
  return nlohmann::json::parse(f);
}

inline std::string read_text(const std::string& path) {
  std::ifstream f(path);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

#ifdef NMPCM_RIG_EXE
// Runs `nmpcm-rig campaign args... --rig NMPCM_RIG_EXE` in-process; the exit status.
inline int campaign(std::vector<std::string> args, std::string* out_text = nullptr,
                    std::string* err_text = nullptr) {
  args.insert(args.begin(), "campaign");
  args.insert(args.end(), {"--rig", NMPCM_RIG_EXE});
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  std::ostringstream out, err;
  const int rc =
      nmpcm::campaign::run_campaign_cli(static_cast<int>(argv.size()), argv.data(), out, err);
  if (out_text) *out_text = out.str();
  if (err_text) *err_text = err.str();
  return rc;
}
#endif

}  // namespace nmpcm::campaign::test
