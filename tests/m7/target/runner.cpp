// The target test runner: runs every NMPCM_TEST linked into the image and
// exits QEMU with the number of failed tests. An optional filter comes from
// QEMU's -append (a substring of "Suite.Name"). Output goes to QEMU's
// semihosting console, which QEMU 7.2 writes to its stderr.
#include <cstring>

#include "nmpcm/boards/qemu_m7/bsp.hpp"
#include "target_test.hpp"

namespace nmpcm::target_test {
namespace {

namespace bsp = nmpcm::boards::qemu_m7;

TestCase* g_first = nullptr;
TestCase* g_last = nullptr;
int g_failures_in_test = 0;
bsp::TextBuf g_detail;

}  // namespace

Registrar::Registrar(TestCase* tc) {
  if (g_last == nullptr) {
    g_first = tc;
  } else {
    g_last->next = tc;
  }
  g_last = tc;
}

int current_failures() {
  return g_failures_in_test;
}

void report_failure(const char* file, int line, const char* expr, const char* detail) {
  ++g_failures_in_test;
  bsp::TextBuf t;
  t.str("  ").str(file).str(":").i64(line).str(": check failed: ").str(expr);
  if (detail[0] != '\0') t.str(" (").str(detail).str(")");
  t.str("\n");
  bsp::semihost_write(t.c_str());
}

const char* describe_near(double a, double b, double tol) {
  g_detail.clear();
  g_detail.str("a=").f(a, 7).str(" b=").f(b, 7).str(" tol=").f(tol, 9);
  return g_detail.c_str();
}

const char* describe_ints(long long a, long long b) {
  g_detail.clear();
  g_detail.str("a=").i64(a).str(" b=").i64(b);
  return g_detail.c_str();
}

int run_all(const char* filter) {
  int failed = 0;
  int ran = 0;
  for (TestCase* tc = g_first; tc != nullptr; tc = tc->next) {
    bsp::TextBuf full;
    full.str(tc->suite).str(".").str(tc->name);
    if (filter[0] == '\0' ? std::strcmp(tc->suite, "SelfCheck") == 0
                          : std::strstr(full.c_str(), filter) == nullptr) {
      continue;  // SelfCheck tests fail on purpose: only run when asked for
    }
    bsp::TextBuf line;
    line.str("[ RUN      ] ").str(full.c_str()).str("\n");
    bsp::semihost_write(line.c_str());
    g_failures_in_test = 0;
    const uint64_t t0 = bsp::instructions();
    tc->body();
    const uint64_t insns = bsp::instructions() - t0;
    ++ran;
    line.clear();
    line.str(g_failures_in_test == 0 ? "[       OK ] " : "[  FAILED  ] ")
        .str(full.c_str())
        .str(" (")
        .u64(insns)
        .str(" instructions)\n");
    bsp::semihost_write(line.c_str());
    if (g_failures_in_test != 0) ++failed;
  }
  bsp::TextBuf summary;
  summary.str("[==========] ")
      .i64(ran)
      .str(" tests ran on the Cortex-M7, ")
      .i64(ran - failed)
      .str(" passed, ")
      .i64(failed)
      .str(" failed; stack high-water ")
      .u64(bsp::stack_high_water_bytes())
      .str(" B\n");
  bsp::semihost_write(summary.c_str());
  if (ran == 0) return 1;  // a filter that matches nothing is an error
  return failed;
}

}  // namespace nmpcm::target_test

// Fails on purpose, to show that a failed check fails the QEMU run (ctest
// m7.target_runner_reports_failure expects a non-zero exit status).
NMPCM_TEST(SelfCheck, DeliberateFailure) {
  NMPCM_EXPECT_NEAR(1.0, 2.0, 0.5);
}

int main() {
  // QEMU's semihosting command line is "argv0 args...": the image path and
  // then the text of -append. The first argument, if any, is the filter.
  static char cmdline[160];
  const char* filter = "";
  if (nmpcm::boards::qemu_m7::semihost_cmdline(cmdline, sizeof cmdline)) {
    const char* space = std::strchr(cmdline, ' ');
    if (space != nullptr) filter = space + 1;
  }
  return nmpcm::target_test::run_all(filter);
}
