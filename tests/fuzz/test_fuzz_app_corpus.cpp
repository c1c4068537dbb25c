// Replays every committed fuzz_app input (tests/fuzz/corpus/app) and every regression
// input (tests/fuzz/regressions/app: crashes the fuzzer found, kept after their fix)
// through the fuzz harness built by g++ against the real nmpcm_app. A violated invariant
// aborts the test binary (the harness's message names it).
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

namespace {

namespace fs = std::filesystem;

// Runs every file of dir; returns how many.
int replay_dir(const std::string& dir) {
  int n = 0;
  if (!fs::is_directory(dir)) return 0;
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_regular_file()) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  for (const auto& p : files) {
    std::ifstream in(p, std::ios::binary);
    const std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(in)),
                                     std::istreambuf_iterator<char>());
    SCOPED_TRACE(p.string());
    EXPECT_EQ(LLVMFuzzerTestOneInput(bytes.data(), bytes.size()), 0);
    ++n;
  }
  return n;
}

TEST(FuzzAppCorpus, EveryCommittedInputHoldsTheInvariants) {
  EXPECT_GT(replay_dir(NMPCM_FUZZ_APP_CORPUS_DIR), 10);
}

TEST(FuzzAppCorpus, EveryRegressionInputHoldsTheInvariants) {
  replay_dir(NMPCM_FUZZ_APP_REGRESSION_DIR);
}

}  // namespace
