// The pieces the host's IPOPT problems share (ipopt_nmpc.cpp, gust_bound.cpp): multiple
// shooting over w = [x_0 u_0 x_1 u_1 ... x_{N-1} u_{N-1} x_N] (12 + 4 variables per interval),
// the dynamics rows x_{k+1} - phi(x_k, u_k) = 0 with [A B] dense and -I.
#pragma once

#include <IpTNLP.hpp>

namespace nmpcm::ipopt::detail {

constexpr int kShootNx = 12;
constexpr int kShootNw = 16;

// Every variable free: lo = -inf, hi = +inf.
inline void all_free(Ipopt::Index n, Ipopt::Number* lo, Ipopt::Number* hi, double inf) {
  for (Ipopt::Index i = 0; i < n; ++i) {
    lo[i] = -inf;
    hi[i] = inf;
  }
}

// The dynamics rows' sparsity of intervals 0..N-1: rows row0 + 12 k + i, the interval's
// variables from var0 + 16 k. Returns the entries written.
inline int shooting_jac_structure(int N, int row0, int var0, Ipopt::Index* iRow,
                                  Ipopt::Index* jCol) {
  int e = 0;
  for (int k = 0; k < N; ++k) {
    for (int i = 0; i < kShootNx; ++i) {
      for (int c = 0; c < kShootNw; ++c) {
        iRow[e] = row0 + k * kShootNx + i;
        jCol[e] = var0 + k * kShootNw + c;
        ++e;
      }
      iRow[e] = row0 + k * kShootNx + i;
      jCol[e] = var0 + (k + 1) * kShootNw + i;
      ++e;
    }
  }
  return e;
}

// One interval's values in that order from its sensitivities AB (12 x 16, row-major).
inline int shooting_jac_values(const double* AB, Ipopt::Number* values) {
  int e = 0;
  for (int i = 0; i < kShootNx; ++i) {
    for (int c = 0; c < kShootNw; ++c) values[e++] = AB[i * kShootNw + c];
    values[e++] = -1.0;
  }
  return e;
}

}  // namespace nmpcm::ipopt::detail
