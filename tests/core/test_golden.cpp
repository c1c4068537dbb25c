// Golden closed-loop trajectories of the NMPC: the paper's step (0, 0, 0.15) -> (5, 5, 5) m
// on the core's own model (double RK4 plant, as host/bench runs it), Nmpc<float, 10, 5>
// driven by the PID's references (the paper layout, NMPC-PID as the firmware runs it) and,
// second, by the full-state guidance references. Every tick's u is compared bit for bit
// with tests/core/golden/*.txt: a refactor of the controller ("move and name") must leave
// every bit of every command unchanged.
//
// The golden files were generated from fa8a444. Regenerate only when a change of the
// arithmetic is intended, and say so in the commit:
//   NMPCM_REGENERATE_GOLDEN=1 ./build/tests/core/test_core_golden
// (writes the files into the source tree, tests/core/golden/). Without the variable a
// missing or different file is a failure; nothing is ever rewritten automatically.
#include <gtest/gtest.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "closed_loop_util.hpp"

#ifndef NMPCM_GOLDEN_DIR
#error "NMPCM_GOLDEN_DIR (the source directory of the golden files) must be defined"
#endif

namespace nmpcm::core::test {
namespace {

constexpr int kGoldenTicks = 300;  // 6 s at Ts = 0.02 s: the climb, the overshoot, the settling

struct Tick {
  uint32_t u[4];
  int status;
};

uint32_t bits(float v) {
  uint32_t b;
  std::memcpy(&b, &v, sizeof b);
  return b;
}

// The closed loop of Nmpc<float, 10, 5> (horizon 10, 5 RK4 steps per interval) with one
// real-time iteration (prepare, then feedback) per tick.
std::vector<Tick> fly(CostLayout layout) {
  using C = Nmpc<float, 10, 5>;
  static C c;  // static: the workspace is large for the stack
  auto s = C::default_settings(layout);
  s.horizon = 10;
  EXPECT_TRUE(c.configure(s));
  using Plant = Rk4<QuadModel<double>, 5>;
  const QuadModel<double> plant;
  CascadedPid<float> pid;
  double x[12] = {};
  for (int i = 0; i < 3; ++i) x[i] = kStepStart[i];
  {
    float xt[12];
    for (int i = 0; i < 12; ++i) xt[i] = float(x[i]);
    const float u0[4] = {c.model().hover_thrust_N(), 0.0f, 0.0f, 0.0f};
    c.reset_trajectory(xt, u0);
  }
  std::vector<Tick> out;
  for (int k = 0; k < kGoldenTicks; ++k) {
    float xt[12];
    for (int i = 0; i < 12; ++i) xt[i] = float(x[i]);
    if (layout == CostLayout::kPaper) {
      float y[8], yN[4];
      paper_references(&pid, xt, s.ts_s, y, yN);
      c.set_reference_constant(y, yN);
    } else {
      float y[16], yN[12];
      full_state_references(c.model(), xt, y, yN);
      c.set_reference_constant(y, yN);
    }
    float u[4];
    c.prepare();
    const SolverStatus st = c.feedback(xt, u);
    Tick t{};
    for (int i = 0; i < 4; ++i) t.u[i] = bits(u[i]);
    t.status = int(st);
    out.push_back(t);
    const double ud[4] = {double(u[0]), double(u[1]), double(u[2]), double(u[3])};
    double xn[12];
    Plant::integrate(plant, x, ud, double(s.ts_s), xn);
    for (int i = 0; i < 12; ++i) x[i] = xn[i];
  }
  return out;
}

// One line per tick: "tick status u0 u1 u2 u3", u as the uint32 bit patterns in hex.
std::string format(const std::vector<Tick>& ticks) {
  std::ostringstream os;
  os << "# Written by tests/core/test_golden.cpp (NMPCM_REGENERATE_GOLDEN=1); do not edit.\n"
     << "# tick status U1 U2 U3 U4 (IEEE-754 float bit patterns, hex)\n";
  char line[96];
  for (size_t k = 0; k < ticks.size(); ++k) {
    const Tick& t = ticks[k];
    std::snprintf(line, sizeof line, "%zu %d %08x %08x %08x %08x\n", k, t.status, unsigned(t.u[0]),
                  unsigned(t.u[1]), unsigned(t.u[2]), unsigned(t.u[3]));
    os << line;
  }
  return os.str();
}

bool parse(const std::string& text, std::vector<Tick>* ticks) {
  std::istringstream is(text);
  std::string line;
  while (std::getline(is, line)) {
    if (line.empty() || line[0] == '#') continue;
    unsigned long k = 0;
    int st = 0;
    unsigned u[4];
    if (std::sscanf(line.c_str(), "%lu %d %x %x %x %x", &k, &st, &u[0], &u[1], &u[2], &u[3]) != 6 ||
        k != ticks->size())
      return false;
    Tick t{};
    for (int i = 0; i < 4; ++i) t.u[i] = uint32_t(u[i]);
    t.status = st;
    ticks->push_back(t);
  }
  return true;
}

float from_bits(uint32_t b) {
  float v;
  std::memcpy(&v, &b, sizeof v);
  return v;
}

void check_against_golden(CostLayout layout, const char* file) {
  const std::vector<Tick> now = fly(layout);
  ASSERT_EQ(now.size(), size_t(kGoldenTicks));
  const std::string path = std::string(NMPCM_GOLDEN_DIR) + "/" + file;
  const char* regen = std::getenv("NMPCM_REGENERATE_GOLDEN");
  if (regen != nullptr && std::strcmp(regen, "1") == 0) {
    std::ofstream f(path, std::ios::binary | std::ios::trunc);
    ASSERT_TRUE(f.good()) << "cannot write " << path;
    f << format(now);
    std::printf("regenerated %s (%d ticks)\n", path.c_str(), kGoldenTicks);
    return;
  }
  std::ifstream f(path, std::ios::binary);
  ASSERT_TRUE(f.good()) << "missing golden file " << path
                        << " (NMPCM_REGENERATE_GOLDEN=1 writes it; see the file's header)";
  std::stringstream ss;
  ss << f.rdbuf();
  std::vector<Tick> golden;
  ASSERT_TRUE(parse(ss.str(), &golden)) << "malformed golden file " << path;
  ASSERT_EQ(golden.size(), now.size()) << path;
  int mismatches = 0;
  for (size_t k = 0; k < now.size(); ++k) {
    EXPECT_EQ(now[k].status, golden[k].status) << "tick " << k;
    for (int i = 0; i < 4; ++i) {
      if (now[k].u[i] != golden[k].u[i]) {
        if (++mismatches <= 8) {
          ADD_FAILURE() << "tick " << k << " u[" << i << "]: " << from_bits(now[k].u[i]) << " (0x"
                        << std::hex << now[k].u[i] << "), golden " << from_bits(golden[k].u[i])
                        << " (0x" << golden[k].u[i] << std::dec << ")";
        }
      }
    }
  }
  EXPECT_EQ(mismatches, 0) << "inputs that differ from " << path;
}

TEST(GoldenClosedLoop, PaperStepNmpcPidN10S5FloatEveryInputBitForBit) {
  check_against_golden(CostLayout::kPaper, "closed_loop_paper_N10_S5_float.txt");
}

TEST(GoldenClosedLoop, PaperStepFullStateN10S5FloatEveryInputBitForBit) {
  check_against_golden(CostLayout::kFullState, "closed_loop_full_N10_S5_float.txt");
}

// The golden comparison can fail: a run whose first command differs in one bit is caught.
TEST(GoldenClosedLoop, FormatRoundTripsAndDetectsOneFlippedBit) {
  std::vector<Tick> a(3);
  for (size_t k = 0; k < a.size(); ++k)
    for (int i = 0; i < 4; ++i) a[k].u[i] = bits(float(k) * 0.5f - float(i));
  std::vector<Tick> b;
  ASSERT_TRUE(parse(format(a), &b));
  ASSERT_EQ(b.size(), a.size());
  for (size_t k = 0; k < a.size(); ++k)
    for (int i = 0; i < 4; ++i) EXPECT_EQ(a[k].u[i], b[k].u[i]);
  a[0].u[0] ^= 1u;
  EXPECT_NE(format(a), format(b));
}

}  // namespace
}  // namespace nmpcm::core::test
