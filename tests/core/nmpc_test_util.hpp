// Shared by the NMPC tests (test_nmpc_*.cpp): the controllers under test, the typed fixture
// (one type across the translation units, so the suite is one), and hover references.
#pragma once

#include <gtest/gtest.h>

#include "core_test_util.hpp"
#include "nmpcm/core/nmpc.hpp"

namespace nmpcm::core::test {

template <typename T>
using Nmpc10 = Nmpc<T, 10, 5>;
template <typename T>
using Nmpc20 = Nmpc<T, 20, 5>;

template <typename T>
class NmpcTest : public ::testing::Test {};
using Scalars = ::testing::Types<float, double>;

// Hover at p: stage references p (or z = p[2] in the paper layout) with the hover thrust.
template <class C>
void set_hover_reference(C* c, const typename C::Settings& s, const double p[3]) {
  using T = typename C::Scalar;
  T y[C::kMaxNy] = {};
  T yN[C::kMaxNyN] = {};
  const T hover = c->model().hover_thrust_N();
  if (s.layout == CostLayout::kPaper) {
    y[0] = T(p[2]);
    y[4] = hover;
    yN[0] = T(p[2]);
  } else {
    for (int i = 0; i < 3; ++i) y[i] = yN[i] = T(p[i]);
    y[12] = hover;
  }
  c->set_reference_constant(y, yN);
}

}  // namespace nmpcm::core::test
