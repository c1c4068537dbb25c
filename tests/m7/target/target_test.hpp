// A minimal unit-test framework for the Cortex-M7 under QEMU: no heap, no
// exceptions, no stdio. Tests register themselves at static-initialisation
// time; the runner (runner.cpp) prints one line per test by semihosting and
// exits QEMU with the number of failed tests as its status (0 = all passed).
//
//   NMPCM_TEST(Suite, Name) { NMPCM_EXPECT_NEAR(x, 1.0f, 1e-6f); }
#pragma once

#include <cstddef>
#include <cstdint>

namespace nmpcm::target_test {

// One registered test (an intrusive singly linked list, in definition order).
struct TestCase {
  const char* suite;
  const char* name;
  void (*body)();
  TestCase* next;
};

// Adds a test to the list; used by NMPCM_TEST.
struct Registrar {
  Registrar(TestCase* tc);
};

// Records a failed check of the running test and prints where and why.
void report_failure(const char* file, int line, const char* expr, const char* detail);
// Number of failed checks in the running test so far.
int current_failures();
// Formats "a=<a> b=<b> tol=<tol>" for the failure report.
const char* describe_near(double a, double b, double tol);
const char* describe_ints(long long a, long long b);

// Runs every registered test whose "Suite.Name" contains `filter` (all if
// filter is empty); returns the number of failed tests.
int run_all(const char* filter);

}  // namespace nmpcm::target_test

#define NMPCM_TEST(suite, name)                                                                  \
  static void nmpcm_test_##suite##_##name();                                                     \
  static ::nmpcm::target_test::TestCase nmpcm_tc_##suite##_##name = {                            \
      #suite, #name, &nmpcm_test_##suite##_##name, nullptr};                                     \
  static ::nmpcm::target_test::Registrar nmpcm_reg_##suite##_##name(&nmpcm_tc_##suite##_##name); \
  static void nmpcm_test_##suite##_##name()

#define NMPCM_EXPECT_TRUE(cond)                                                       \
  do {                                                                                \
    if (!(cond)) ::nmpcm::target_test::report_failure(__FILE__, __LINE__, #cond, ""); \
  } while (0)

#define NMPCM_ASSERT_TRUE(cond)                                            \
  do {                                                                     \
    if (!(cond)) {                                                         \
      ::nmpcm::target_test::report_failure(__FILE__, __LINE__, #cond, ""); \
      return;                                                              \
    }                                                                      \
  } while (0)

#define NMPCM_EXPECT_EQ(a, b)                                       \
  do {                                                              \
    const long long nmpcm_a_ = static_cast<long long>(a);           \
    const long long nmpcm_b_ = static_cast<long long>(b);           \
    if (nmpcm_a_ != nmpcm_b_)                                       \
      ::nmpcm::target_test::report_failure(                         \
          __FILE__, __LINE__, #a " == " #b,                         \
          ::nmpcm::target_test::describe_ints(nmpcm_a_, nmpcm_b_)); \
  } while (0)

#define NMPCM_EXPECT_NEAR(a, b, tol)                                          \
  do {                                                                        \
    const double nmpcm_a_ = static_cast<double>(a);                           \
    const double nmpcm_b_ = static_cast<double>(b);                           \
    const double nmpcm_t_ = static_cast<double>(tol);                         \
    const double nmpcm_d_ = nmpcm_a_ - nmpcm_b_;                              \
    if (!(nmpcm_d_ <= nmpcm_t_ && -nmpcm_d_ <= nmpcm_t_))                     \
      ::nmpcm::target_test::report_failure(                                   \
          __FILE__, __LINE__, #a " ~ " #b,                                    \
          ::nmpcm::target_test::describe_near(nmpcm_a_, nmpcm_b_, nmpcm_t_)); \
  } while (0)
